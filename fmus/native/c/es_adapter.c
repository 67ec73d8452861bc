/*
 * es_adapter.c - the extremum-seeking scan-rate adapter of
 * es_controller_fmu/extremum_seeking.py (ExtremumSeekingAdapter.step), operation for
 * operation: line metric and performance q at tau_k, the MOPP gradient estimate eta,
 * tau_{k+1} = tau_k + eps_k h (Kahan-compensated), the optimiser's forward-Euler step in
 * tau with the rate limit, the projection of eps_hat onto [eps_min + a, eps_max - a],
 * and the dithered eps at tau_{k+1}. Outputs depend on the state only. Under law =
 * "robust" the Newton step of nat_robust_law.c replaces the MOPP gradient, with its gain
 * and its relative rate limit.
 */
/* The windows live on the heap: model_rings lists them, fmi2_glue.c frees and copies them. */
#define NAT_HEAP_STATE 1

struct NatModel {
    NatValues v;
    double a, omega, gain, lo, hi, start, rate_max; /* as ExtremumSeekingAdapter's slots */
    double kappa, rho;                              /* robust_gain, robust_rate_max */
    int robust;                                     /* law = "robust" */
    double mopp_gain, mopp_phase;                   /* MoppEstimator's */
    double eps, tau, tau_c, eps_hat, q, L_e, L_s, eta;
    int limit_active, optimiser_on;
    NatLineMetric metric;
    NatMovingIntegral mopp;
    NatGaussNewton newton;
};

static int model_rings(NatModel *m, NatRing **rings) {
    rings[0] = &m->metric.max.mono;
    rings[1] = &m->metric.max.edge;
    rings[2] = &m->metric.integral.samples;
    rings[3] = &m->metric.delay.samples;
    rings[4] = &m->mopp.samples;
    return 5 + nat_gn_rings(&m->newton, rings + 5);
}

static void model_publish(NatModel *m) {
    double *r = m->v.r;
    r[R_eps] = m->eps;
    r[R_eps_hat] = m->eps_hat;
    r[R_tau] = m->tau;
    r[R_q] = m->q;
    r[R_L_e] = m->L_e;
    r[R_eta] = m->eta;
    m->v.b[B_limit_active] = m->limit_active ? fmi2True : fmi2False;
    m->v.b[B_optimiser_on] = m->optimiser_on ? fmi2True : fmi2False;
}

static void model_defaults(NatModel *m) {
    memset(m, 0, sizeof *m);
    nat_defaults(&m->v);
}

static int model_configure(NatInstance *inst, NatModel *m, int report) {
    double x[NAT_N_PARAMETERS];
    int none[NAT_N_PARAMETERS];
    NatPerformance perf;
    nat_params_from_fmu(&m->v, x, none);
    if (nat_params_check(inst, &m->v, x, none, &perf, report)) return -1;
    double a = x[P_a], omega = x[P_omega];
    m->a = a;
    m->omega = omega;
    m->gain = a * a * omega * x[P_delta];
    m->lo = x[P_eps_min] + a;
    m->hi = x[P_eps_max] - a;
    /* optimiser_start None: ExtremumSeekingParams.optimiser_start_tau, T_l + 2 pi/omega */
    m->start = none[P_optimiser_start] ? x[P_line_period] + 2.0 * NAT_PI / omega
                                       : x[P_optimiser_start];
    m->rate_max = x[P_rate_max];
    if (nat_metric_init(inst, report, &m->metric, x[P_line_period], x[P_p], x[P_tau_phi], &perf))
        return -1;
    if (nat_check_width(inst, report, "MovingIntegral width", 2.0 * NAT_PI / omega, 0))
        return -1;
    m->mopp.width = 2.0 * NAT_PI / omega;
    nat_integral_reset(&m->mopp);
    m->mopp_gain = omega / (a * NAT_PI);
    m->mopp_phase = omega * x[P_tau_phi];
    m->robust = strcmp(m->v.s[S_law], "robust") == 0;
    m->kappa = x[P_robust_gain];
    m->rho = x[P_robust_rate_max];
    if (m->robust &&
        nat_gn_init(inst, report, &m->newton, a, omega, x[P_line_period], x[P_p], &perf,
                    strcmp(m->v.s[S_robust_target], "mean") == 0, x[P_robust_slope_min],
                    x[P_robust_slope_max]))
        return -1;
    /* _init_scalars: eps_hat0 projected; the dither is zero at tau = 0 */
    double eps_hat = x[P_eps_hat0];
    if (m->lo > eps_hat) eps_hat = m->lo; /* max(eps_hat0, lo) */
    if (m->hi < eps_hat) eps_hat = m->hi; /* min(., hi) */
    m->eps_hat = eps_hat;
    m->eps = eps_hat;
    m->tau = 0.0;
    m->tau_c = 0.0;
    m->q = 0.0;
    m->L_e = 0.0;
    m->L_s = eps_hat;
    m->eta = 0.0;
    m->limit_active = eps_hat <= m->lo || eps_hat >= m->hi;
    m->optimiser_on = m->start <= 0.0;
    model_publish(m);
    return 0;
}

static void model_inputs_set(NatModel *m) { (void)m; /* the outputs depend on the state only */ }

static int model_do_step(NatInstance *inst, NatModel *m, double t, double h) {
    double e_z = m->v.r[R_e_z], L_e, L_s, q, integral;
    (void)t;
    if (!(h >= 0.0 && -HUGE_VAL < e_z && e_z < HUGE_VAL)) {
        char sh[40], se[40];
        nat_log(inst, fmi2Error, "%s: step needs h >= 0 and a finite e_z, got h=%s, e_z=%s",
                NAT_MODEL_IDENTIFIER, nat_repr(h, sh, sizeof sh), nat_repr(e_z, se, sizeof se));
        return -1;
    }
    double tau = m->tau, eps = m->eps, eps_hat = m->eps_hat, eta, newton = 0.0;
    if (nat_metric_push(inst, &m->metric, tau, e_z, eps, &L_e, &L_s, &q)) return -1;
    if (!m->robust) {
        if (nat_integral_push(inst, &m->mopp, tau, q * sin(m->omega * tau - m->mopp_phase),
                              &integral))
            return -1;
        eta = m->mopp_gain * integral;
    } else {
        if (nat_gn_push(inst, &m->newton, tau, e_z, eps, L_e, eps_hat, &newton)) return -1;
        eta = m->newton.gradient;
    }
    /* tau_{k+1} = tau_k + eps_k h, Kahan-compensated over 10^6 steps. */
    double dtau = eps * h;
    double y = dtau - m->tau_c;
    double tau_next = tau + y;
    m->tau_c = (tau_next - tau) - y;
    double start = m->start;
    if (tau >= start) {
        double rate, limit;
        if (!m->robust) {
            rate = m->gain * eta;
            limit = m->rate_max;
        } else {
            rate = m->kappa * newton;
            limit = m->rho * eps_hat; /* |d ln eps_hat/d tau| <= rho */
            if (limit > m->rate_max) limit = m->rate_max;
        }
        if (rate > limit) rate = limit;
        else if (rate < -limit) rate = -limit;
        eps_hat += rate * dtau;
    }
    double lo = m->lo, hi = m->hi;
    /* Projection onto [eps_min + a, eps_max - a]: the integrator cannot wind up. */
    if (eps_hat >= hi) {
        eps_hat = hi;
        m->limit_active = 1;
    } else if (eps_hat <= lo) {
        eps_hat = lo;
        m->limit_active = 1;
    } else {
        m->limit_active = 0;
    }
    double eps_next = eps_hat + m->a * sin(m->omega * tau_next);
    lo -= m->a; /* last guard; inactive while eps_hat is projected */
    hi += m->a;
    m->eps = eps_next < lo ? lo : (eps_next > hi ? hi : eps_next);
    m->eps_hat = eps_hat;
    m->tau = tau_next;
    m->optimiser_on = tau_next >= start;
    m->q = q;
    m->L_e = L_e;
    m->L_s = L_s;
    m->eta = eta;
    model_publish(m);
    return 0;
}
