/*
 * nat_robust_law.c - the robust adaptation law of es_controller_fmu/robust_law.py
 * (GaussNewtonLaw), operation for operation: the rate behind the line metric (at the
 * line maximum for p = inf, |e_z|^p-weighted over the line otherwise) and its dither
 * phase, the least-squares slope dL_e/deps over the MOPP window (clamped), the model of
 * the line metric at eps_hat, and the Gauss-Newton step with central differences of the
 * performance function.
 */

typedef struct {
    double a, omega, p, period, slope_min, slope_max;
    int is_max, mean_share;
    NatPerformance perf;
    NatMovingArgMax behind;                /* p = inf */
    NatMovingIntegral w_1, w_eps, w_sin;   /* finite p: |e_z|^p, |e_z|^p eps, |e_z|^p sin */
    NatMovingIntegral w_l, w_e, w_le, w_ee, w_s; /* the MOPP window's moments */
    double slope, gradient, eps_e;
} NatGaussNewton;

/* Its rings, for the FMU state and the glue's frees and copies; returns how many. */
static int nat_gn_rings(NatGaussNewton *g, NatRing **rings) {
    NatMovingIntegral *w[] = {&g->w_1, &g->w_eps, &g->w_sin, &g->w_l, &g->w_e,
                              &g->w_le, &g->w_ee, &g->w_s};
    rings[0] = &g->behind.mono;
    rings[1] = &g->behind.edge;
    for (int k = 0; k < 8; ++k) rings[2 + k] = &w[k]->samples;
    return 10;
}

/* GaussNewtonLaw(params); the windows' buffers are kept. */
static int nat_gn_init(const NatInstance *inst, int report, NatGaussNewton *g, double a,
                       double omega, double line_period, double p, const NatPerformance *perf,
                       int mean_share, double slope_min, double slope_max) {
    g->a = a;
    g->omega = omega;
    g->p = p;
    g->perf = *perf;
    g->mean_share = mean_share;
    g->slope_min = slope_min;
    g->slope_max = slope_max;
    g->is_max = isinf(p);
    double period = 2.0 * NAT_PI / omega; /* ExtremumSeekingParams.dither_period */
    g->period = period;
    if (g->is_max) {
        if (nat_check_width(inst, report, "MovingArgMax width", line_period, 0)) return -1;
    } else {
        if (nat_check_width(inst, report, "MovingIntegral width", line_period, 0)) return -1;
    }
    if (nat_check_width(inst, report, "MovingIntegral width", period, 0)) return -1;
    g->behind.width = line_period;
    nat_argmax_reset(&g->behind);
    NatMovingIntegral *lines[] = {&g->w_1, &g->w_eps, &g->w_sin};
    for (int k = 0; k < 3; ++k) {
        lines[k]->width = line_period;
        nat_integral_reset(lines[k]);
    }
    NatMovingIntegral *moments[] = {&g->w_l, &g->w_e, &g->w_le, &g->w_ee, &g->w_s};
    for (int k = 0; k < 5; ++k) {
        moments[k]->width = period;
        nat_integral_reset(moments[k]);
    }
    g->slope = slope_max;
    g->gradient = 0.0;
    g->eps_e = 0.0;
    return 0;
}

/* newton_step: (d, G) of the model at (L, L_s), derivatives by central differences. */
static int nat_gn_newton(const NatInstance *inst, const NatGaussNewton *g, double L, double L_s,
                         double slope, double *step, double *gradient_out) {
    const NatPerformance *f = &g->perf;
    double h_l = 1e-3 * (1.0 + fabs(L)); /* _FD_L */
    double h_s = 1e-2 * L_s;             /* _FD_S */
    double q_0 = nat_performance_q(f, L, L_s);
    double q_lp = nat_performance_q(f, L + h_l, L_s);
    double q_lm = nat_performance_q(f, L - h_l, L_s);
    double q_sp = nat_performance_q(f, L, L_s + h_s);
    double q_sm = nat_performance_q(f, L, L_s - h_s);
    double gradient = (q_lp - q_lm) / (2.0 * h_l) * slope + (q_sp - q_sm) / (2.0 * h_s);
    double curvature = (q_lp - 2.0 * q_0 + q_lm) / (h_l * h_l) * slope * slope +
                       (q_sp - 2.0 * q_0 + q_sm) / (h_s * h_s);
    if (!(isfinite(gradient) && isfinite(curvature))) {
        char s1[40], s2[40], s3[40], s4[40], s5[40], s6[40], s7[40];
        nat_log(inst, fmi2Error, "%s: the robust law's Newton step needs a finite performance "
                "next to L_e = %s nm, L_s = %s; the performance function gave q = %s, %s, %s, "
                "%s, %s", NAT_MODEL_IDENTIFIER, nat_repr(L, s1, sizeof s1),
                nat_repr(L_s, s2, sizeof s2), nat_repr(q_0, s3, sizeof s3),
                nat_repr(q_lp, s4, sizeof s4), nat_repr(q_lm, s5, sizeof s5),
                nat_repr(q_sp, s6, sizeof s6), nat_repr(q_sm, s7, sizeof s7));
        return -1;
    }
    *gradient_out = gradient;
    if (curvature < 0.0) *step = -gradient / curvature;
    else if (gradient > 0.0) *step = HUGE_VAL;
    else *step = gradient < 0.0 ? -HUGE_VAL : 0.0;
    return 0;
}

/* GaussNewtonLaw.push: the Newton step d from eps_hat after the sample at tau. */
static int nat_gn_push(const NatInstance *inst, NatGaussNewton *g, double tau, double e_z,
                       double eps, double L_e, double eps_hat, double *step) {
    double eps_e, s_e, value;
    if (g->is_max) {
        if (nat_argmax_push(inst, &g->behind, tau, fabs(e_z), eps, &value)) return -1;
        eps_e = g->behind.payload_at;
        s_e = sin(g->omega * g->behind.tau_at);
    } else {
        double weight = pow(fabs(e_z), g->p); /* finite: the line metric has checked it */
        double s = sin(g->omega * tau), total, with_eps, with_sin;
        if (nat_integral_push(inst, &g->w_1, tau, weight, &total)) return -1;
        if (nat_integral_push(inst, &g->w_eps, tau, weight * eps, &with_eps)) return -1;
        if (nat_integral_push(inst, &g->w_sin, tau, weight * s, &with_sin)) return -1;
        if (total > 0.0) {
            eps_e = with_eps / total;
            s_e = with_sin / total;
        } else { /* no error over the line: the newest sample stands for it */
            eps_e = eps;
            s_e = s;
        }
    }
    double i_l, i_e, i_le, i_ee, i_s;
    if (nat_integral_push(inst, &g->w_l, tau, L_e, &i_l)) return -1;
    if (nat_integral_push(inst, &g->w_e, tau, eps_e, &i_e)) return -1;
    if (nat_integral_push(inst, &g->w_le, tau, L_e * eps_e, &i_le)) return -1;
    if (nat_integral_push(inst, &g->w_ee, tau, eps_e * eps_e, &i_ee)) return -1;
    if (nat_integral_push(inst, &g->w_s, tau, s_e, &i_s)) return -1;
    double span = tau < g->period ? tau : g->period; /* history since tau = 0 */
    double spread = span * i_ee - i_e * i_e;
    double slope = spread > 0.0 ? (span * i_le - i_l * i_e) / spread : g->slope_max;
    if (slope < g->slope_min) slope = g->slope_min;
    else if (slope > g->slope_max) slope = g->slope_max;
    double offset = eps_hat - eps_e;
    if (g->mean_share && span > 0.0) offset += g->a * (i_s / span);
    double L_model = L_e + slope * offset, gradient;
    if (nat_gn_newton(inst, g, L_model, eps_hat, slope, step, &gradient)) return -1;
    g->slope = slope;
    g->gradient = gradient;
    g->eps_e = eps_e;
    return 0;
}
