/*
 * xy_controller.c - the XY controllers of fmus/xy_controller_fmu.py: per axis
 * G_c(s) = (xy_gain/s) prod_i C_i(s) with the scan pattern's internal models at eps
 * times their frequencies (nat_imc.c), fed with r - p; and the calculated parameter
 * eps_bar, the stability limit of the sampled-data XY loops at 10 kHz, computed here at
 * initialisation by the method of plant_models.stability.xy_stability_limit (below).
 */
/* The eps scan of plant_models.stability: a geometric grid, then bisection. */
#define NAT_EPS_SCAN_MIN 1e-3
#define NAT_EPS_SCAN_MAX 4.0
#define NAT_EPS_SCAN_POINTS 420
#define NAT_BISECT_RTOL 1e-10
#define NAT_LOOP_MAX 10 /* actuator (<= 5 states) + controller (<= 5 states) */

struct NatModel {
    NatValues v;
    double h;
    NatImc cx, cy;
};

/* One axis's sampled-data loop at step h: the plant's ZOH and the controller. */
typedef struct {
    int np, nc;
    double phi_p[NAT_DSS_MAX * NAT_DSS_MAX], gamma_p[NAT_DSS_MAX], c_p[NAT_DSS_MAX];
    double c_c[2 * NAT_IMC_MAX + 1];
    const NatImc *ctrl;
} NatLoop;

/*
 * Spectral radius minus one of the closed loop at eps (>= 0 means unstable):
 * u_k = C_c xc_k (no feedthrough), xc_{k+1} uses e_k = r_k - C_p x_k, so
 * A = [[Phi_p, Gamma_p C_c], [-Gamma_c C_p, Phi_c]] (stability._axis_margin).
 */
static int nat_loop_margin(const NatLoop *l, double eps, double *margin) {
    double a[NAT_LOOP_MAX * NAT_LOOP_MAX], phi_c[(2 * NAT_IMC_MAX + 1) * (2 * NAT_IMC_MAX + 1)],
        gamma_c[2 * NAT_IMC_MAX + 1], re[NAT_LOOP_MAX], im[NAT_LOOP_MAX];
    int np = l->np, nc = l->nc, n = np + nc;
    nat_imc_discrete(l->ctrl, eps, phi_c, gamma_c);
    for (int i = 0; i < np; ++i) {
        for (int j = 0; j < np; ++j) a[i * n + j] = l->phi_p[i * np + j];
        for (int j = 0; j < nc; ++j) a[i * n + np + j] = l->gamma_p[i] * l->c_c[j];
    }
    for (int i = 0; i < nc; ++i) {
        for (int j = 0; j < np; ++j) a[(np + i) * n + j] = -gamma_c[i] * l->c_p[j];
        for (int j = 0; j < nc; ++j) a[(np + i) * n + np + j] = phi_c[i * nc + j];
    }
    if (nat_eigenvalues(n, a, re, im)) return -1;
    double radius = 0.0;
    for (int i = 0; i < n; ++i) radius = fmax(radius, hypot(re[i], im[i]));
    *margin = radius - 1.0;
    return 0;
}

/*
 * The first eps at which the loop becomes unstable, to NAT_BISECT_RTOL (the stable side
 * of the bracket, stability._first_instability); HUGE_VAL if stable up to the grid's end.
 * -1 with a message in err if it is unstable at the grid's start or eigenvalues fail.
 */
static int nat_first_instability(const NatLoop *l, const char *what, double *limit, char *err,
                                 size_t errsize) {
    double log_lo = log10(NAT_EPS_SCAN_MIN), log_hi = log10(NAT_EPS_SCAN_MAX);
    double step = (log_hi - log_lo) / (NAT_EPS_SCAN_POINTS - 1), margin, lo, hi = 0.0;
    if (nat_loop_margin(l, NAT_EPS_SCAN_MIN, &margin)) goto eig_failed;
    if (margin >= 0.0) {
        snprintf(err, errsize, "%s: the XY loop is unstable already at eps = %g", what,
                 NAT_EPS_SCAN_MIN);
        return -1;
    }
    lo = NAT_EPS_SCAN_MIN;
    for (int k = 1; k < NAT_EPS_SCAN_POINTS; ++k) {
        /* numpy.geomspace: 10^(log_lo + k step), with the end points exact */
        double eps = k == NAT_EPS_SCAN_POINTS - 1 ? NAT_EPS_SCAN_MAX
                                                  : pow(10.0, (double)k * step + log_lo);
        if (nat_loop_margin(l, eps, &margin)) goto eig_failed;
        if (margin >= 0.0) {
            hi = eps;
            break;
        }
        lo = eps;
    }
    if (hi == 0.0) {
        *limit = HUGE_VAL;
        return 0;
    }
    while (hi - lo > NAT_BISECT_RTOL * hi) {
        double mid = 0.5 * (lo + hi);
        if (nat_loop_margin(l, mid, &margin)) goto eig_failed;
        if (margin >= 0.0) hi = mid;
        else lo = mid;
    }
    *limit = lo;
    return 0;
eig_failed:
    snprintf(err, errsize, "%s: the closed-loop eigenvalues did not converge", what);
    return -1;
}

/* eps_bar of the sampled-data XY loops sampled at h (xy_stability_limit). */
static int nat_eps_bar(const NatPattern *p, double gain, int set, double h, double *eps_bar,
                       char *err, size_t errsize) {
    const NatRealisation *plants[2] = {&NAT_GXO[set], &NAT_GYO[set]};
    char pattern[160];
    nat_pattern_repr(p, pattern, sizeof pattern);
    *eps_bar = HUGE_VAL;
    for (int axis = 0; axis < 2; ++axis) {
        NatInternalModel models[NAT_IMC_MAX];
        int m = nat_pattern_models(p, axis, models);
        NatImc ctrl;
        NatLoop l;
        char what[200], name[64];
        snprintf(name, sizeof name, "%s %s", NAT_PATTERN_NAMES[p->name_index].short_name,
                 axis ? "Y" : "X");
        snprintf(what, sizeof what, "%s %s axis", pattern, axis ? "Y" : "X");
        if (nat_imc_init(&ctrl, gain, models, m, h, 1.0, name, err, errsize)) return -1;
        l.np = plants[axis]->n;
        l.nc = nat_imc_order(&ctrl);
        l.ctrl = &ctrl;
        if (nat_zoh(l.np, plants[axis]->a, plants[axis]->b, h, l.phi_p, l.gamma_p)) {
            snprintf(err, errsize, "%s: the actuator cannot be discretised", what);
            return -1;
        }
        memcpy(l.c_p, plants[axis]->c, sizeof l.c_p);
        nat_imc_output_row(&ctrl, l.c_c);
        double limit;
        if (nat_first_instability(&l, what, &limit, err, errsize)) return -1;
        if (limit < *eps_bar) *eps_bar = limit;
    }
    return 0;
}

static void model_defaults(NatModel *m) {
    memset(m, 0, sizeof *m);
    nat_defaults(&m->v);
    m->h = NAT_DEFAULT_STEP;
}

static int model_configure(NatInstance *inst, NatModel *m, int report) {
    NatModel built = *m; /* committed only when everything is right */
    NatValues *v = &built.v;
    NatPattern p;
    int set;
    double gain, eps_bar, sample_period;
    char err[512];
    if (nat_scan_pattern(inst, v, report, &p) ||
        nat_real(inst, v, P_xy_gain, report, &gain) ||
        nat_choice(inst, v, P_coefficients, report, &set) ||
        nat_real(inst, v, P_sample_period, report, &sample_period))
        return -1;
    set = nat_coefficient_set(NAT_PARAMETERS[P_coefficients].choices[set]);
    double eps = fmax(v->r[R_eps], 0.0);
    NatInternalModel models[NAT_IMC_MAX];
    char name[64];
    const char *pattern_name = NAT_PATTERN_NAMES[p.name_index].short_name;
    int failed = 0;
    snprintf(name, sizeof name, "%s X", pattern_name);
    failed = nat_imc_init(&built.cx, gain, models, nat_pattern_models(&p, 0, models), built.h,
                          eps, name, err, sizeof err);
    if (!failed) {
        snprintf(name, sizeof name, "%s Y", pattern_name);
        failed = nat_imc_init(&built.cy, gain, models, nat_pattern_models(&p, 1, models),
                              built.h, eps, name, err, sizeof err);
    }
    if (!failed) failed = nat_eps_bar(&p, gain, set, sample_period, &eps_bar, err, sizeof err);
    if (failed) {
        if (report)
            nat_log(inst, fmi2Error, "%s: parameters 'xy_gain', 'pattern', 'n_lines', "
                    "'coefficients', 'sample_period': %s", NAT_MODEL_IDENTIFIER, err);
        return -1;
    }
    v->r[R_eps_bar] = eps_bar;
    v->r[R_u_x] = nat_imc_output(&built.cx);
    v->r[R_u_y] = nat_imc_output(&built.cy);
    *m = built;
    return 0;
}

static void model_inputs_set(NatModel *m) { (void)m; /* outputs depend on the state only */ }

static int model_do_step(NatInstance *inst, NatModel *m, double t, double h) {
    char a[40], b[40];
    (void)t;
    if (h != m->h) {
        if (h == 0.0) return 0;
        if (!(isfinite(h) && h > 0.0)) {
            nat_log(inst, fmi2Error, "%s: %s: step h must be a finite positive time in s, "
                    "got %s", NAT_MODEL_IDENTIFIER, m->cx.name, nat_repr(h, a, sizeof a));
            return -1;
        }
        nat_imc_set_step(&m->cx, h);
        nat_imc_set_step(&m->cy, h);
        m->h = h;
    }
    double eps = m->v.r[R_eps], eps_bar = m->v.r[R_eps_bar];
    if (eps >= eps_bar) {
        nat_log(inst, fmi2Error, "%s: eps = %.6g is not below the XY stability limit eps_bar "
                "= %.6g of these settings: the loop would diverge; lower the adapter's "
                "eps_max", NAT_MODEL_IDENTIFIER, eps, eps_bar);
        return -1;
    }
    if (nat_imc_set_eps(&m->cx, eps) || nat_imc_set_eps(&m->cy, eps)) {
        nat_log(inst, fmi2Error, "%s: %s: eps must be a finite scan-rate multiplier >= 0, got %s",
                NAT_MODEL_IDENTIFIER, m->cx.name, nat_repr(eps, b, sizeof b));
        return -1;
    }
    nat_imc_step(&m->cx, m->v.r[R_r_x] - m->v.r[R_p_x]);
    nat_imc_step(&m->cy, m->v.r[R_r_y] - m->v.r[R_p_y]);
    m->v.r[R_u_x] = nat_imc_output(&m->cx);
    m->v.r[R_u_y] = nat_imc_output(&m->cy);
    return 0;
}
