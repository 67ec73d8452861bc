/*
 * nat_eig.c - eigenvalues of a small real nonsymmetric matrix, for the closed-loop
 * stability checks (plant_models.stability uses numpy.linalg.eigvals, i.e. LAPACK dgeev):
 * balancing by powers of two, reduction to upper Hessenberg form by stabilised elementary
 * similarity transforms, then the Francis double-shift QR iteration. These are the
 * classic EISPACK routines balanc, elmhes and hqr (as in Press et al., Numerical Recipes,
 * 2nd ed., sec. 11.5-11.6), written here with 1-based indices like the originals.
 *
 * The loop matrices are badly scaled (a 1e-4 s step against controller weights of 1e8),
 * which is why balancing comes first: it makes the eigenvalues accurate to about the unit
 * round-off times the norm of the balanced matrix.
 */
#define NAT_EIG_MAX 12

/* Balance a (1-based, n x n) in place by diagonal similarity with powers of two. */
static void nat_balance(int n, double a[NAT_EIG_MAX + 1][NAT_EIG_MAX + 1]) {
    const double radix = 2.0, sqrdx = radix * radix;
    int done = 0;
    while (!done) {
        done = 1;
        for (int i = 1; i <= n; ++i) {
            double r = 0.0, c = 0.0;
            for (int j = 1; j <= n; ++j)
                if (j != i) {
                    c += fabs(a[j][i]);
                    r += fabs(a[i][j]);
                }
            if (c != 0.0 && r != 0.0) {
                double g = r / radix, f = 1.0, s = c + r;
                while (c < g) {
                    f *= radix;
                    c *= sqrdx;
                }
                g = r * radix;
                while (c > g) {
                    f /= radix;
                    c /= sqrdx;
                }
                if ((c + r) / f < 0.95 * s) {
                    done = 0;
                    g = 1.0 / f;
                    for (int j = 1; j <= n; ++j) a[i][j] *= g;
                    for (int j = 1; j <= n; ++j) a[j][i] *= f;
                }
            }
        }
    }
}

/* Reduce a to upper Hessenberg form (elimination with pivoting); clears below it. */
static void nat_hessenberg(int n, double a[NAT_EIG_MAX + 1][NAT_EIG_MAX + 1]) {
    for (int m = 2; m < n; ++m) {
        double x = 0.0;
        int i = m;
        for (int j = m; j <= n; ++j)
            if (fabs(a[j][m - 1]) > fabs(x)) {
                x = a[j][m - 1];
                i = j;
            }
        if (i != m) {
            for (int j = m - 1; j <= n; ++j) {
                double t = a[i][j];
                a[i][j] = a[m][j];
                a[m][j] = t;
            }
            for (int j = 1; j <= n; ++j) {
                double t = a[j][i];
                a[j][i] = a[j][m];
                a[j][m] = t;
            }
        }
        if (x != 0.0) {
            for (i = m + 1; i <= n; ++i) {
                double y = a[i][m - 1];
                if (y != 0.0) {
                    y /= x;
                    a[i][m - 1] = y;
                    for (int j = m; j <= n; ++j) a[i][j] -= y * a[m][j];
                    for (int j = 1; j <= n; ++j) a[j][m] += y * a[j][i];
                }
            }
        }
    }
    for (int i = 3; i <= n; ++i)
        for (int j = 1; j <= i - 2; ++j) a[i][j] = 0.0; /* the multipliers: not part of H */
}

static double nat_sign(double a, double b) { return b >= 0.0 ? fabs(a) : -fabs(a); }

/* Eigenvalues (wr + i wi, 1-based) of the upper Hessenberg a, which is destroyed.
 * -1 if an eigenvalue does not converge in 30 iterations. */
static int nat_hqr(int n, double a[NAT_EIG_MAX + 1][NAT_EIG_MAX + 1], double *wr,
                   double *wi) {
    int nn, m, l, its;
    double z = 0.0, y, x, w, v, u, t, s, r = 0.0, q = 0.0, p = 0.0, anorm = 0.0;
    for (int i = 1; i <= n; ++i)
        for (int j = (i > 1 ? i - 1 : 1); j <= n; ++j) anorm += fabs(a[i][j]);
    nn = n;
    t = 0.0; /* accumulated exceptional shifts */
    while (nn >= 1) {
        its = 0;
        do {
            /* Look for a single small subdiagonal element. */
            for (l = nn; l >= 2; --l) {
                s = fabs(a[l - 1][l - 1]) + fabs(a[l][l]);
                if (s == 0.0) s = anorm;
                if (fabs(a[l][l - 1]) + s == s) {
                    a[l][l - 1] = 0.0;
                    break;
                }
            }
            x = a[nn][nn];
            if (l == nn) { /* one root found */
                wr[nn] = x + t;
                wi[nn--] = 0.0;
            } else {
                y = a[nn - 1][nn - 1];
                w = a[nn][nn - 1] * a[nn - 1][nn];
                if (l == nn - 1) { /* two roots found */
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) { /* a real pair */
                        z = p + nat_sign(z, p);
                        wr[nn - 1] = wr[nn] = x + z;
                        if (z != 0.0) wr[nn] = x - w / z;
                        wi[nn - 1] = wi[nn] = 0.0;
                    } else { /* a complex pair */
                        wr[nn - 1] = wr[nn] = x + p;
                        wi[nn - 1] = -(wi[nn] = z);
                    }
                    nn -= 2;
                } else { /* no roots yet: a double-shift QR step */
                    if (its == 30) return -1;
                    if (its == 10 || its == 20) { /* exceptional shift */
                        t += x;
                        for (int i = 1; i <= nn; ++i) a[i][i] -= x;
                        s = fabs(a[nn][nn - 1]) + fabs(a[nn - 1][nn - 2]);
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    /* Look for two consecutive small subdiagonal elements. */
                    for (m = nn - 2; m >= l; --m) {
                        z = a[m][m];
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / a[m + 1][m] + a[m][m + 1];
                        q = a[m + 1][m + 1] - z - r - s;
                        r = a[m + 2][m + 1];
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s;
                        q /= s;
                        r /= s;
                        if (m == l) break;
                        u = fabs(a[m][m - 1]) * (fabs(q) + fabs(r));
                        v = fabs(p) * (fabs(a[m - 1][m - 1]) + fabs(z) + fabs(a[m + 1][m + 1]));
                        if (u + v == v) break;
                    }
                    for (int i = m + 2; i <= nn; ++i) {
                        a[i][i - 2] = 0.0;
                        if (i != m + 2) a[i][i - 3] = 0.0;
                    }
                    /* The double QR step on rows l..nn and columns m..nn. */
                    for (int k = m; k <= nn - 1; ++k) {
                        if (k != m) {
                            p = a[k][k - 1];
                            q = a[k + 1][k - 1];
                            r = 0.0;
                            if (k != nn - 1) r = a[k + 2][k - 1];
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) {
                                p /= x;
                                q /= x;
                                r /= x;
                            }
                        }
                        if ((s = nat_sign(sqrt(p * p + q * q + r * r), p)) != 0.0) {
                            if (k == m) {
                                if (l != m) a[k][k - 1] = -a[k][k - 1];
                            } else {
                                a[k][k - 1] = -s * x;
                            }
                            p += s;
                            x = p / s;
                            y = q / s;
                            z = r / s;
                            q /= p;
                            r /= p;
                            for (int j = k; j <= nn; ++j) { /* row modification */
                                p = a[k][j] + q * a[k + 1][j];
                                if (k != nn - 1) {
                                    p += r * a[k + 2][j];
                                    a[k + 2][j] -= p * z;
                                }
                                a[k + 1][j] -= p * y;
                                a[k][j] -= p * x;
                            }
                            int mmin = nn < k + 3 ? nn : k + 3;
                            for (int i = l; i <= mmin; ++i) { /* column modification */
                                p = x * a[i][k] + y * a[i][k + 1];
                                if (k != nn - 1) {
                                    p += z * a[i][k + 2];
                                    a[i][k + 2] -= p * r;
                                }
                                a[i][k + 1] -= p * q;
                                a[i][k] -= p;
                            }
                        }
                    }
                }
            }
        } while (l < nn - 1);
    }
    return 0;
}

/* Eigenvalues of the row-major n x n matrix m (0-based re[], im[]); -1 on failure. */
static int nat_eigenvalues(int n, const double *m, double *re, double *im) {
    double a[NAT_EIG_MAX + 1][NAT_EIG_MAX + 1], wr[NAT_EIG_MAX + 1], wi[NAT_EIG_MAX + 1];
    if (n < 1 || n > NAT_EIG_MAX) return -1;
    for (int i = 1; i <= n; ++i)
        for (int j = 1; j <= n; ++j) {
            a[i][j] = m[(i - 1) * n + (j - 1)];
            /* Balancing divides an infinite column sum by 4 for ever: refuse it here. */
            if (!isfinite(a[i][j])) return -1;
        }
    nat_balance(n, a);
    nat_hessenberg(n, a);
    if (nat_hqr(n, a, wr, wi)) return -1;
    for (int i = 0; i < n; ++i) {
        re[i] = wr[i + 1];
        im[i] = wi[i + 1];
    }
    return 0;
}
