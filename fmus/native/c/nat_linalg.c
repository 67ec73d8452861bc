/*
 * nat_linalg.c - small dense linear algebra: matrix products, a pivoted LU solve, the
 * matrix exponential, and the exact zero-order-hold discretisation of a state-space
 * model (plant_models.lti.DiscreteStateSpace, which uses scipy.linalg.expm).
 *
 * Matrices are row-major double arrays of at most NAT_NMAX x NAT_NMAX. The sizes here:
 * the augmented ZOH matrix of a 5th-order actuator is 6 x 6.
 */
#define NAT_NMAX 12

/* out = a b (n x n); out must not alias a or b. */
static void nat_matmul(int n, const double *a, const double *b, double *out) {
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            double s = 0.0;
            for (int k = 0; k < n; ++k) s += a[i * n + k] * b[k * n + j];
            out[i * n + j] = s;
        }
}

/* Solve a x = b for n right-hand sides (b is n x n, overwritten by x); a is destroyed.
 * Gaussian elimination with partial pivoting; -1 if a is singular. */
static int nat_solve(int n, double *a, double *b) {
    for (int k = 0; k < n; ++k) {
        int p = k;
        for (int i = k + 1; i < n; ++i)
            if (fabs(a[i * n + k]) > fabs(a[p * n + k])) p = i;
        if (a[p * n + k] == 0.0) return -1;
        if (p != k) {
            for (int j = 0; j < n; ++j) {
                double t = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = t;
                t = b[k * n + j];
                b[k * n + j] = b[p * n + j];
                b[p * n + j] = t;
            }
        }
        for (int i = k + 1; i < n; ++i) {
            double f = a[i * n + k] / a[k * n + k];
            if (f == 0.0) continue;
            for (int j = k; j < n; ++j) a[i * n + j] -= f * a[k * n + j];
            for (int j = 0; j < n; ++j) b[i * n + j] -= f * b[k * n + j];
        }
    }
    for (int k = n - 1; k >= 0; --k)
        for (int j = 0; j < n; ++j) {
            double s = b[k * n + j];
            for (int i = k + 1; i < n; ++i) s -= a[k * n + i] * b[i * n + j];
            b[k * n + j] = s / a[k * n + k];
        }
    return 0;
}

/*
 * out = e^a (n x n): scaling and squaring with the [13/13] Pade approximant (Higham 2005,
 * "The scaling and squaring method for the matrix exponential revisited"): a is scaled by
 * 2^-s so that its 1-norm is at most theta_13 = 5.37, where the approximant's backward
 * error is below the unit round-off, then squared s times. scipy.linalg.expm uses the
 * same approximant for matrices of this norm. -1 if the Pade denominator is singular.
 */
static int nat_expm(int n, const double *a, double *out) {
    static const double b[14] = {
        64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
        40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    const double theta13 = 5.371920351148152;
    double as[NAT_NMAX * NAT_NMAX] = {0}, a2[NAT_NMAX * NAT_NMAX], a4[NAT_NMAX * NAT_NMAX],
        a6[NAT_NMAX * NAT_NMAX], t[NAT_NMAX * NAT_NMAX] = {0}, u[NAT_NMAX * NAT_NMAX],
        v[NAT_NMAX * NAT_NMAX], p[NAT_NMAX * NAT_NMAX], q[NAT_NMAX * NAT_NMAX];
    int nn = n * n;
    if (n < 1 || n > NAT_NMAX) return -1;
    double norm = 0.0;
    for (int j = 0; j < n; ++j) {
        double col = 0.0;
        for (int i = 0; i < n; ++i) col += fabs(a[i * n + j]);
        if (col > norm) norm = col;
    }
    /* A non-finite or astronomically large norm has no meaningful exponential, and
       the int conversion of its log would be undefined. */
    if (!isfinite(norm) || norm > 1e300) return -1;
    int s = 0;
    if (norm > theta13) s = (int)ceil(log2(norm / theta13));
    for (int k = 0; k < nn; ++k) as[k] = ldexp(a[k], -s); /* exact: a power of two */
    nat_matmul(n, as, as, a2);
    nat_matmul(n, a2, a2, a4);
    nat_matmul(n, a4, a2, a6);
    /* u = as (a6 (b13 a6 + b11 a4 + b9 a2) + b7 a6 + b5 a4 + b3 a2 + b1 I) */
    for (int k = 0; k < nn; ++k) t[k] = b[13] * a6[k] + b[11] * a4[k] + b[9] * a2[k];
    nat_matmul(n, a6, t, u);
    for (int k = 0; k < nn; ++k) u[k] += b[7] * a6[k] + b[5] * a4[k] + b[3] * a2[k];
    for (int i = 0; i < n; ++i) u[i * n + i] += b[1];
    nat_matmul(n, as, u, t);
    memcpy(u, t, sizeof(double) * (size_t)nn);
    /* v = a6 (b12 a6 + b10 a4 + b8 a2) + b6 a6 + b4 a4 + b2 a2 + b0 I */
    for (int k = 0; k < nn; ++k) t[k] = b[12] * a6[k] + b[10] * a4[k] + b[8] * a2[k];
    nat_matmul(n, a6, t, v);
    for (int k = 0; k < nn; ++k) v[k] += b[6] * a6[k] + b[4] * a4[k] + b[2] * a2[k];
    for (int i = 0; i < n; ++i) v[i * n + i] += b[0];
    /* (v - u) r = (v + u) */
    for (int k = 0; k < nn; ++k) {
        p[k] = v[k] - u[k];
        q[k] = v[k] + u[k];
    }
    if (nat_solve(n, p, q)) return -1;
    for (int k = 0; k < s; ++k) {
        nat_matmul(n, q, q, t);
        memcpy(q, t, sizeof(double) * (size_t)nn);
    }
    memcpy(out, q, sizeof(double) * (size_t)nn);
    return 0;
}

/*
 * The exact ZOH of x' = A x + B u over a step h with u held: Phi = e^{A h} and
 * Gamma = int_0^h e^{A s} ds B, from one exponential of the augmented matrix
 * [[A h, B h], [0, 0]] (as plant_models.lti._zoh). n <= NAT_NMAX - 1.
 */
NAT_MAYBE_UNUSED static int nat_zoh(int n, const double *a, const double *b, double h, double *phi,
                   double *gamma) {
    double aug[NAT_NMAX * NAT_NMAX], e[NAT_NMAX * NAT_NMAX];
    int m = n + 1;
    memset(aug, 0, sizeof aug);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) aug[i * m + j] = a[i * n + j] * h;
        aug[i * m + n] = b[i] * h;
    }
    if (nat_expm(m, aug, e)) return -1;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) phi[i * n + j] = e[i * m + j];
        gamma[i] = e[i * m + n];
    }
    return 0;
}
