/*
 * scan_generator.c - the scan generator of fmus/scan_generator_fmu.py: r(tau) of the
 * configured pattern, the line index and scan_done, computed whenever tau is set (direct
 * feedthrough, so a Gauss-Seidel master reads this communication point's reference), and
 * the calculated parameter tau_end. Stateless: a step does nothing.
 */
struct NatModel {
    NatValues v;
    NatPattern p;
    double tau_stop; /* tau at the end of the requested scans */
    int configured;
};

/* The outputs at the current tau (ScanGeneratorFmu._set_tau). */
static void scan_outputs(NatModel *m) {
    double tau = m->v.r[R_tau], rx, ry;
    nat_pattern_reference(&m->p, tau, &rx, &ry);
    m->v.r[R_r_x] = rx;
    m->v.r[R_r_y] = ry;
    m->v.i[I_line] = tau >= 0.0 ? nat_pattern_line(&m->p, tau) : -1;
    m->v.b[B_scan_done] = tau >= m->tau_stop ? fmi2True : fmi2False;
}

static void model_defaults(NatModel *m) {
    memset(m, 0, sizeof *m);
    nat_defaults(&m->v);
}

static int model_configure(NatInstance *inst, NatModel *m, int report) {
    NatValues *v = &m->v;
    NatPattern p;
    int scans;
    if (nat_scan_pattern(inst, v, report, &p) || nat_integer(inst, v, P_scans, report, &scans))
        return -1;
    m->p = p;
    v->r[R_tau_end] = p.tau_end;
    m->tau_stop = (double)scans * p.tau_end;
    m->configured = 1;
    scan_outputs(m);
    return 0;
}

static void model_inputs_set(NatModel *m) {
    if (m->configured) scan_outputs(m);
}

static int model_do_step(NatInstance *inst, NatModel *m, double t, double h) {
    (void)inst;
    (void)m;
    (void)t;
    (void)h;
    return 0;
}
