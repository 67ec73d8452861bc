/*
 * fixed_rate_adapter.c - the fixed-rate scan-rate adapter of es_controller_fmu/fixed_rate.py
 * (FixedRateAdapter.step): eps = eps_fixed, t summed with Kahan compensation and
 * tau = eps t; the same line metric and q as the extremum-seeking adapter.
 */
/* The windows live on the heap: model_rings lists them, fmi2_glue.c frees and copies them. */
#define NAT_HEAP_STATE 1

struct NatModel {
    NatValues v;
    double eps, tau, t, t_c, q, L_e, L_s;
    NatLineMetric metric;
};

static int model_rings(NatModel *m, NatRing **rings) {
    rings[0] = &m->metric.max.mono;
    rings[1] = &m->metric.max.edge;
    rings[2] = &m->metric.integral.samples;
    rings[3] = &m->metric.delay.samples;
    return 4;
}

static void model_publish(NatModel *m) {
    double *r = m->v.r;
    r[R_eps] = m->eps;
    r[R_eps_hat] = m->eps;
    r[R_tau] = m->tau;
    r[R_q] = m->q;
    r[R_L_e] = m->L_e;
    r[R_eta] = 0.0;
    m->v.b[B_limit_active] = fmi2False;
    m->v.b[B_optimiser_on] = fmi2False;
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
    if (nat_metric_init(inst, report, &m->metric, x[P_line_period], x[P_p], x[P_tau_phi], &perf))
        return -1;
    m->eps = x[P_eps_fixed];
    m->tau = m->t = m->t_c = 0.0;
    m->q = m->L_e = 0.0;
    m->L_s = m->eps;
    model_publish(m);
    return 0;
}

static void model_inputs_set(NatModel *m) { (void)m; /* the outputs depend on the state only */ }

static int model_do_step(NatInstance *inst, NatModel *m, double t, double h) {
    double e_z = m->v.r[R_e_z];
    (void)t;
    if (!(h >= 0.0 && -HUGE_VAL < e_z && e_z < HUGE_VAL)) {
        char sh[40], se[40];
        nat_log(inst, fmi2Error, "%s: step needs h >= 0 and a finite e_z, got h=%s, e_z=%s",
                NAT_MODEL_IDENTIFIER, nat_repr(h, sh, sizeof sh), nat_repr(e_z, se, sizeof se));
        return -1;
    }
    if (nat_metric_push(inst, &m->metric, m->tau, e_z, m->eps, &m->L_e, &m->L_s, &m->q))
        return -1;
    /* t summed with Kahan compensation; tau = eps t exactly, not a sum of eps h. */
    double t0 = m->t, y = h - m->t_c, t_next = t0 + y;
    m->t_c = (t_next - t0) - y;
    m->t = t_next;
    m->tau = m->eps * t_next;
    model_publish(m);
    return 0;
}
