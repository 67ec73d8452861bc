/*
 * nat_pattern.c - the scan patterns of plant_models.scan_patterns: their constants, the
 * reference r(tau), where a scan ends, the line index, and the internal models the XY
 * controllers need. Same formulas in the same order as the Python code, so the scan
 * generator's outputs are those of plant_models to the last bit (same libm).
 */
enum { NAT_RASTER, NAT_TRIANGULAR_RASTER, NAT_SPIRAL, NAT_CYCLOID, NAT_LISSAJOUS };
enum { NAT_NOTCH, NAT_DOUBLE_ZERO };

/* The names of the 'pattern' parameter (plant_models.scan_patterns.PATTERNS). */
static const struct {
    const char *name;
    int kind;
    const char *class_name; /* for messages, as the pattern's repr() */
    const char *short_name; /* the pattern class's name, as controllers are named */
} NAT_PATTERN_NAMES[] = {
    {"raster", NAT_RASTER, "SinusoidalRaster", "raster"},
    {"sinusoidal_raster", NAT_RASTER, "SinusoidalRaster", "raster"},
    {"triangular_raster", NAT_TRIANGULAR_RASTER, "TriangularRaster", "triangular_raster"},
    {"spiral", NAT_SPIRAL, "Spiral", "spiral"},
    {"cycloid", NAT_CYCLOID, "Cycloid", "cycloid"},
    {"lissajous", NAT_LISSAJOUS, "Lissajous", "lissajous"},
};

typedef struct {
    int kind;
    int name_index; /* into NAT_PATTERN_NAMES */
    double size, line_period;
    int n_lines;
    double amplitude, omega_l, omega_fr, omega_fs, omega_ly, tau_end;
} NatPattern;

/* One internal model C(s) at w = eps * base (plant_models.controllers.InternalModel). */
typedef struct {
    int kind;
    double base, zeta, c;
} NatInternalModel;

/* Set up a pattern by its parameter name; -1 for an unknown name. */
static int nat_pattern_init(NatPattern *p, const char *name, double size, double line_period,
                            int n_lines) {
    int found = -1;
    for (size_t k = 0; k < sizeof NAT_PATTERN_NAMES / sizeof NAT_PATTERN_NAMES[0]; ++k)
        if (strcmp(name, NAT_PATTERN_NAMES[k].name) == 0) found = (int)k;
    if (found < 0) return -1;
    p->kind = NAT_PATTERN_NAMES[found].kind;
    p->name_index = found;
    p->size = size;
    p->line_period = line_period;
    p->n_lines = n_lines;
    p->amplitude = 0.5 * size;
    p->omega_l = NAT_TWO_PI / line_period;
    p->omega_fr = NAT_TWO_PI / ((double)(2 * n_lines - 1) * line_period);
    p->omega_fs = NAT_TWO_PI / ((double)(4 * n_lines) * line_period);
    p->omega_ly = p->omega_l * (double)(2 * n_lines - 1) / (double)(2 * n_lines);
    if (p->kind == NAT_SPIRAL || p->kind == NAT_LISSAJOUS)
        p->tau_end = (double)n_lines * line_period;
    else /* raster, triangular raster, cycloid: N - 1/2 line periods */
        p->tau_end = (double)(2 * n_lines - 1) * line_period / 2.0;
    return 0;
}

/* The pattern as Python's repr() shows it, for messages. */
NAT_MAYBE_UNUSED static const char *nat_pattern_repr(const NatPattern *p, char *buf,
                                                     size_t size) {
    char a[40], b[40];
    snprintf(buf, size, "%s(size=%s, line_period=%s, n_lines=%d)",
             NAT_PATTERN_NAMES[p->name_index].class_name, nat_repr(p->size, a, sizeof a),
             nat_repr(p->line_period, b, sizeof b), p->n_lines);
    return buf;
}

/* The paper's triangle wave: period 2 pi, range [-1, 1] (scan_patterns.tri). */
NAT_MAYBE_UNUSED static double nat_tri(double phase) {
    double phi = nat_pymod(phase, NAT_TWO_PI);
    if (phi < NAT_HALF_PI) return (2.0 / NAT_PI) * phi;
    if (phi < 1.5 * NAT_PI) return 2.0 - (2.0 / NAT_PI) * phi;
    return -4.0 + (2.0 / NAT_PI) * phi;
}

/* The reference (r_x, r_y) in um at scan progress tau. */
NAT_MAYBE_UNUSED static void nat_pattern_reference(const NatPattern *p, double tau,
                                                   double *rx, double *ry) {
    double a = p->amplitude;
    switch (p->kind) {
    case NAT_RASTER:
        *rx = a * sin(p->omega_l * tau - NAT_HALF_PI);
        *ry = a * sin(p->omega_fr * tau - NAT_HALF_PI);
        break;
    case NAT_TRIANGULAR_RASTER:
        *rx = a * nat_tri(p->omega_l * tau - NAT_HALF_PI);
        *ry = a * nat_tri(p->omega_fr * tau - NAT_HALF_PI);
        break;
    case NAT_SPIRAL: {
        double r = a * sin(p->omega_fs * tau);
        double ang = p->omega_l * tau;
        *rx = r * cos(ang);
        *ry = r * sin(ang);
        break;
    }
    case NAT_CYCLOID: {
        double ang = p->omega_l * tau;
        *rx = -a * cos(ang);
        *ry = a * sin(ang) + a * sin(p->omega_fr * tau - NAT_HALF_PI);
        break;
    }
    default: /* NAT_LISSAJOUS */
        *rx = a * sin(p->omega_l * tau - NAT_HALF_PI);
        *ry = a * sin(p->omega_ly * tau - NAT_HALF_PI);
        break;
    }
}

/* 0-based index of the line containing tau >= 0 (ScanPattern.line_index), clamped to int. */
NAT_MAYBE_UNUSED static int nat_pattern_line(const NatPattern *p, double tau) {
    /* tau within 1e-9 line periods of a boundary counts as on it (_LINE_TOL). */
    double line = floor(tau / p->line_period + 1e-9);
    return line >= (double)INT_MAX ? INT_MAX : (int)line;
}

static NatInternalModel nat_notch(double base) {
    NatInternalModel m = {NAT_NOTCH, base, 1.0, 500.0};
    return m;
}

static NatInternalModel nat_double_zero(double base) {
    NatInternalModel m = {NAT_DOUBLE_ZERO, base, 1.0, 500.0};
    return m;
}

/* The internal models of axis 0 (X) or 1 (Y) (ScanPattern.internal_models); their count. */
NAT_MAYBE_UNUSED static int nat_pattern_models(const NatPattern *p, int axis,
                                               NatInternalModel *out) {
    switch (p->kind) {
    case NAT_RASTER:
    case NAT_TRIANGULAR_RASTER:
        out[0] = axis == 0 ? nat_notch(p->omega_l) : nat_double_zero(p->omega_fr);
        return 1;
    case NAT_SPIRAL:
        out[0] = nat_notch(p->omega_l + p->omega_fs);
        out[1] = nat_notch(p->omega_l - p->omega_fs);
        return 2;
    case NAT_CYCLOID:
        out[0] = nat_notch(p->omega_l);
        if (axis == 0) return 1;
        out[1] = nat_double_zero(p->omega_fr);
        return 2;
    default: /* NAT_LISSAJOUS */
        out[0] = nat_notch(axis == 0 ? p->omega_l : p->omega_ly);
        return 1;
    }
}

/* The pattern of the shared scan parameters, as the wrappers' scan_pattern() builds it:
 * pattern, scan_size, line_period and n_lines checked in that order; 0, or -1 with the
 * message logged. */
static int nat_scan_pattern(const NatInstance *inst, const NatValues *v, int report,
                            NatPattern *p) {
    int kind, n_lines;
    double size, line_period;
    if (nat_choice(inst, v, P_pattern, report, &kind) ||
        nat_real(inst, v, P_scan_size, report, &size) ||
        nat_real(inst, v, P_line_period, report, &line_period) ||
        nat_integer(inst, v, P_n_lines, report, &n_lines))
        return -1;
    if (nat_pattern_init(p, NAT_PARAMETERS[P_pattern].choices[kind], size, line_period,
                         n_lines)) {
        if (report) /* a choice of the Python wrapper that nat_pattern.c does not know */
            nat_log(inst, fmi2Error, "%s: parameter 'pattern': no C implementation of '%s'",
                    NAT_MODEL_IDENTIFIER, NAT_PARAMETERS[P_pattern].choices[kind]);
        return -1;
    }
    return 0;
}
