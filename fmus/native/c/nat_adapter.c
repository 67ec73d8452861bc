/*
 * nat_adapter.c - what the scan-rate adapters share (es_controller_fmu): the parameter
 * checks of param_spec.Parameter.check_field with their messages, the performance
 * functions of performance.py (performance_params parsed as parse_performance_params
 * does, the built-ins resolved as resolve_performance does; a user 'module:function' is
 * refused, it can only run in Python) and the line metric of line_metric.py (L_e, L_s,
 * q).
 *
 * The generated adapter_params.h (included after this file) holds the parameter table,
 * the FMU-to-Python conversions and the sequence of checks of the parameter dataclass.
 */

/* Python's repr() of a str (ASCII escapes; other bytes pass through as UTF-8). */
static const char *nat_repr_str(const char *s, char *buf, size_t size) {
    char quote = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    size_t j = 0;
    if (size < 8) return "";
    buf[j++] = quote;
    for (; *s && j + 6 < size; ++s) {
        unsigned char c = (unsigned char)*s;
        if (c == (unsigned char)quote || c == '\\') {
            buf[j++] = '\\';
            buf[j++] = (char)c;
        } else if (c == '\n' || c == '\r' || c == '\t') {
            buf[j++] = '\\';
            buf[j++] = c == '\n' ? 'n' : (c == '\r' ? 'r' : 't');
        } else if (c < 32 || c == 127) {
            j += (size_t)snprintf(buf + j, size - j, "\\x%02x", c);
        } else {
            buf[j++] = (char)c;
        }
    }
    buf[j++] = quote;
    buf[j] = '\0';
    return buf;
}

/*
 * Parameter.check_field of a Real (param_spec.py): value in range, else the message
 * "<Class>.<name> must be [a finite] real number <range>[ (unit)], got <repr>".
 * low_is/high_is quote a bound made of other parameters (Linear.text; NULL: none).
 */
static int nat_check_real(const NatInstance *inst, int report, const char *where, double x,
                          int has_low, double low, int low_open, int has_high, double high,
                          int high_open, int allow_inf, const char *low_is,
                          const char *high_is, const char *unit) {
    int bad = isnan(x) || (isinf(x) && !(allow_inf && x > 0)) ||
              (has_low && (x < low || (low_open && x == low))) ||
              (has_high && (x > high || (high_open && x == high)));
    if (!bad) return 0;
    if (report) {
        char lo[128] = "", hi[128] = "", expected[300], shown[40];
        if (has_low)
            snprintf(lo, sizeof lo, "%s %g%s%s%s", low_open ? ">" : ">=", low,
                     low_is ? " (" : "", low_is ? low_is : "", low_is ? ")" : "");
        if (has_high)
            snprintf(hi, sizeof hi, "%s %g%s%s%s", high_open ? "<" : "<=", high,
                     high_is ? " (" : "", high_is ? high_is : "", high_is ? ")" : "");
        snprintf(expected, sizeof expected, "%s%s%s", lo, (has_low && has_high) ? " and " : "",
                 hi);
        if (!has_low && !has_high) snprintf(expected, sizeof expected, "any value");
        nat_log(inst, fmi2Error, "%s: %s must be %s %s%s%s%s, got %s", NAT_MODEL_IDENTIFIER,
                where, allow_inf ? "a real number" : "a finite real number", expected,
                unit ? " (" : "", unit ? unit : "", unit ? ")" : "",
                nat_repr(x, shown, sizeof shown));
    }
    return -1;
}

/*
 * Parameter.check_field of a String with choices: one of them (exactly), else
 * "<Class>.<name> must be one of ['a', 'b'], got <repr>".
 */
NAT_MAYBE_UNUSED static int nat_check_choice(const NatInstance *inst, int report,
                                             const char *where, const char *value,
                                             const char *const *choices, int n,
                                             const char *choices_text) {
    for (int k = 0; k < n; ++k)
        if (strcmp(value, choices[k]) == 0) return 0;
    if (report) {
        char shown[2 * NAT_STRLEN];
        nat_log(inst, fmi2Error, "%s: %s must be one of %s, got %s", NAT_MODEL_IDENTIFIER,
                where, choices_text, nat_repr_str(value, shown, sizeof shown));
    }
    return -1;
}

/* ---- performance functions ------------------------------------------------------------ */
#define NAT_PERF_MAX_PARAMS 4

/* A built-in of performance.BUILTIN_PERFORMANCE (the table is generated). */
typedef struct {
    const char *name;
    int kind; /* NAT_PERF_... */
    int n;
    const char *keys[NAT_PERF_MAX_PARAMS]; /* sorted */
    double defaults[NAT_PERF_MAX_PARAMS];
    const char *allowed; /* ", ".join(sorted(defaults)) or "none" */
} NatBuiltinPerformance;

enum { NAT_PERF_SETPOINT, NAT_PERF_SETPOINT_SPEED, NAT_PERF_ASYMMETRIC_SETPOINT,
       NAT_PERF_SPEED_ACCURACY };

/* A bound performance function q(L_e, L_s). */
typedef struct {
    int kind;
    double e_star, w, w_over, w_under;
    char name[32]; /* for messages; plain data, so the state stays copyable */
} NatPerformance;

static double nat_performance_q(const NatPerformance *f, double L_e, double L_s) {
    double d;
    switch (f->kind) {
    case NAT_PERF_SETPOINT:
        d = L_e - f->e_star;
        return -d * d;
    case NAT_PERF_SETPOINT_SPEED:
        d = L_e - f->e_star;
        return f->w * L_s - d * d;
    case NAT_PERF_ASYMMETRIC_SETPOINT:
        d = L_e - f->e_star;
        return -(d > 0.0 ? f->w_over : f->w_under) * d * d;
    default: /* NAT_PERF_SPEED_ACCURACY */
        return f->w * L_s - L_e * L_e;
    }
}

static int nat_is_space(char c) { return c == ' ' || (c >= '\t' && c <= '\r'); }

/* Strip white space in place (str.strip). */
static char *nat_strip_inplace(char *s) {
    while (nat_is_space(*s)) ++s;
    char *end = s + strlen(s);
    while (end > s && nat_is_space(end[-1])) *--end = '\0';
    return s;
}

/* str.isidentifier for ASCII names. */
static int nat_is_identifier(const char *s) {
    if (!(*s == '_' || (*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z'))) return 0;
    for (++s; *s; ++s)
        if (!(*s == '_' || (*s >= 'A' && *s <= 'Z') || (*s >= 'a' && *s <= 'z') ||
              (*s >= '0' && *s <= '9')))
            return 0;
    return 1;
}

/* Python's float(str) for a stripped string: decimal only, '_' between digits. */
static int nat_py_float(const char *s, double *out) {
    char clean[NAT_STRLEN];
    size_t j = 0, n = strlen(s);
    if (n == 0 || n >= sizeof clean) return -1;
    for (size_t i = 0; i < n; ++i) {
        if (s[i] == '_') {
            if (i == 0 || i + 1 >= n || !(s[i - 1] >= '0' && s[i - 1] <= '9') ||
                !(s[i + 1] >= '0' && s[i + 1] <= '9'))
                return -1;
            continue;
        }
        if (s[i] == 'x' || s[i] == 'X') return -1; /* strtod reads hex, Python does not */
        clean[j++] = s[i];
    }
    clean[j] = '\0';
    char *end;
    *out = strtod(clean, &end);
    return *end == '\0' ? 0 : -1;
}

static int nat_compare_strings(const void *a, const void *b) {
    return strcmp(*(const char *const *)a, *(const char *const *)b);
}

/*
 * performance and performance_params as LineMetricParams takes them:
 * normalise_performance_params (parse) then resolve_performance (a built-in, or refuse);
 * parse_only stops after the first.
 */
static int nat_performance(const NatInstance *inst, int report, const char *name,
                           const char *params_text, double e_star,
                           const NatBuiltinPerformance *builtins, int n_builtins,
                           const char *builtin_list, int parse_only, NatPerformance *out) {
    char text[NAT_STRLEN], shown[2 * NAT_STRLEN], shown2[4 * NAT_STRLEN + 8];
    const char *keys[NAT_STRLEN / 2];
    double values[NAT_STRLEN / 2];
    int n = 0;
    snprintf(text, sizeof text, "%s", params_text);
    for (char *c = text; *c; ++c)
        if (*c == ';') *c = ',';
    for (char *item = text, *next; item; item = next) {
        next = strchr(item, ',');
        if (next) *next++ = '\0';
        item = nat_strip_inplace(item);
        if (*item == '\0') continue;
        char given[NAT_STRLEN]; /* the item as given, for the message */
        snprintf(given, sizeof given, "%s", item);
        char *eq = strchr(item, '=');
        char *key = item, *value = NULL;
        if (eq) {
            *eq = '\0';
            value = nat_strip_inplace(eq + 1);
        }
        key = nat_strip_inplace(key);
        if (eq == NULL || !nat_is_identifier(key)) {
            if (report)
                nat_log(inst, fmi2Error, "%s: performance_params: expected 'name=value' items "
                        "separated by ',' or ';', got %s in %s", NAT_MODEL_IDENTIFIER,
                        nat_repr_str(given, shown, sizeof shown),
                        nat_repr_str(params_text, shown2, sizeof shown2));
            return -1;
        }
        for (int k = 0; k < n; ++k) {
            if (strcmp(keys[k], key) == 0) {
                if (report)
                    nat_log(inst, fmi2Error, "%s: performance_params: %s is given twice in %s",
                            NAT_MODEL_IDENTIFIER, nat_repr_str(key, shown, sizeof shown),
                            nat_repr_str(params_text, shown2, sizeof shown2));
                return -1;
            }
        }
        double x;
        if (nat_py_float(value, &x) || !isfinite(x)) {
            if (report)
                nat_log(inst, fmi2Error, "%s: performance_params: %s must be a finite real "
                        "number, got %s", NAT_MODEL_IDENTIFIER,
                        nat_repr_str(key, shown, sizeof shown),
                        nat_repr_str(value, shown2, sizeof shown2));
            return -1;
        }
        keys[n] = key;
        values[n] = x;
        n += 1;
    }
    char stripped[NAT_STRLEN];
    if (parse_only) return 0; /* the FMU wrapper parses performance_params first */
    snprintf(stripped, sizeof stripped, "%s", name);
    const char *key = nat_strip_inplace(stripped);
    for (int b = 0; b < n_builtins; ++b) {
        const NatBuiltinPerformance *f = &builtins[b];
        if (strcmp(key, f->name) != 0) continue;
        double bound[NAT_PERF_MAX_PARAMS];
        const char *unknown[NAT_STRLEN / 2];
        int n_unknown = 0;
        memcpy(bound, f->defaults, sizeof bound);
        for (int k = 0; k < n; ++k) {
            int found = 0;
            for (int d = 0; d < f->n; ++d) {
                if (strcmp(keys[k], f->keys[d]) == 0) {
                    bound[d] = values[k];
                    found = 1;
                }
            }
            if (!found) unknown[n_unknown++] = keys[k];
        }
        if (n_unknown) {
            if (report) {
                char list[2 * NAT_STRLEN + 8] = "[";
                qsort(unknown, (size_t)n_unknown, sizeof unknown[0], nat_compare_strings);
                for (int k = 0; k < n_unknown; ++k) {
                    size_t used = strlen(list);
                    snprintf(list + used, sizeof list - used, "%s%s", k ? ", " : "",
                             nat_repr_str(unknown[k], shown, sizeof shown));
                }
                strncat(list, "]", sizeof list - strlen(list) - 1);
                nat_log(inst, fmi2Error, "%s: performance_params: %s not understood by "
                        "performance %s (its parameters: %s)", NAT_MODEL_IDENTIFIER, list,
                        nat_repr_str(f->name, shown2, sizeof shown2), f->allowed);
            }
            return -1;
        }
        memset(out, 0, sizeof *out);
        out->kind = f->kind;
        snprintf(out->name, sizeof out->name, "%s", f->name);
        out->e_star = e_star;
        for (int d = 0; d < f->n; ++d) {
            if (strcmp(f->keys[d], "w") == 0) out->w = bound[d];
            else if (strcmp(f->keys[d], "w_over") == 0) out->w_over = bound[d];
            else if (strcmp(f->keys[d], "w_under") == 0) out->w_under = bound[d];
        }
        return 0;
    }
    if (strchr(name, ':') == NULL) {
        if (report)
            nat_log(inst, fmi2Error, "%s: performance: unknown performance function %s; "
                    "expected one of %s or 'module:function'", NAT_MODEL_IDENTIFIER,
                    nat_repr_str(name, shown, sizeof shown), builtin_list);
        return -1;
    }
    if (report)
        nat_log(inst, fmi2Error, "%s: parameter 'performance' = %s is a user function "
                "('module:function'), which runs in Python only: the native FMU has the "
                "built-in performance functions %s; use %s for a user function",
                NAT_MODEL_IDENTIFIER, nat_repr_str(name, shown, sizeof shown),
                builtin_list, NAT_PYTHON_COUNTERPART);
    return -1;
}

/* ---- the line metric ------------------------------------------------------------------ */
typedef struct {
    int is_max; /* p = inf: moving max of |e_z| */
    double p, inv_p, inv_t;
    NatMovingMax max;
    NatMovingIntegral integral;
    NatDelayLine delay;
    NatPerformance perf;
} NatLineMetric;

/* windows._check_width: a finite width > 0 (>= 0 for the delay). */
static int nat_check_width(const NatInstance *inst, int report, const char *what, double w,
                           int allow_zero) {
    if (isfinite(w) && (allow_zero ? w >= 0.0 : w > 0.0)) return 0;
    if (report) {
        char shown[40];
        nat_log(inst, fmi2Error, "%s: %s must be a finite number %s, got %s",
                NAT_MODEL_IDENTIFIER, what, allow_zero ? ">= 0" : "> 0",
                nat_repr(w, shown, sizeof shown));
    }
    return -1;
}

/* LineMetric(params): windows sized by line_period, delay tau_phi. Buffers are kept. */
static int nat_metric_init(const NatInstance *inst, int report, NatLineMetric *m,
                           double line_period, double p, double tau_phi,
                           const NatPerformance *perf) {
    m->perf = *perf;
    if (nat_check_width(inst, report, "DelayLine delay", tau_phi, 1)) return -1;
    m->delay.delay = tau_phi;
    nat_delay_reset(&m->delay);
    m->is_max = isinf(p);
    if (m->is_max) {
        if (nat_check_width(inst, report, "MovingMax width", line_period, 0)) return -1;
        m->max.width = line_period;
    } else {
        if (nat_check_width(inst, report, "MovingIntegral width", line_period, 0)) return -1;
        m->integral.width = line_period;
    }
    nat_max_reset(&m->max);
    nat_integral_reset(&m->integral);
    m->p = p;
    m->inv_p = m->is_max ? 0.0 : 1.0 / p;
    m->inv_t = 1.0 / line_period;
    return 0;
}

/* LineMetric.push: (L_e, L_s, q) of the sample e_z at tau and the rate eps from tau on. */
static int nat_metric_push(const NatInstance *inst, NatLineMetric *m, double tau, double e_z,
                           double eps, double *L_e, double *L_s, double *q) {
    char shown[40], shown2[40], shown3[40], shown4[40];
    if (m->is_max) {
        if (nat_max_push(inst, &m->max, tau, fabs(e_z), L_e)) return -1;
    } else {
        double integral, power = pow(fabs(e_z), m->p);
        if (isinf(power)) { /* Python's float ** raises OverflowError here */
            nat_log(inst, fmi2Error, "%s: |e_z|^p overflows: e_z = %s nm with p = %s; the Z "
                    "loop has diverged", NAT_MODEL_IDENTIFIER, nat_repr(e_z, shown, sizeof shown),
                    nat_repr(m->p, shown2, sizeof shown2));
            return -1;
        }
        if (nat_integral_push(inst, &m->integral, tau, power, &integral)) return -1;
        /* A tiny negative from cancellation in the running sum must not give NaN. */
        *L_e = integral > 0.0 ? pow(integral * m->inv_t, m->inv_p) : 0.0;
    }
    if (nat_delay_push(inst, &m->delay, tau, eps, L_s)) return -1;
    *q = nat_performance_q(&m->perf, *L_e, *L_s);
    if (!isfinite(*q)) { /* a NaN or inf would poison the windows for good */
        nat_log(inst, fmi2Error, "%s: the performance function '%s' returned q = %s for L_e = "
                "%s nm, L_s = %s (e_z = %s nm); it must be finite", NAT_MODEL_IDENTIFIER,
                m->perf.name,
                nat_repr(*q, shown, sizeof shown), nat_repr(*L_e, shown2, sizeof shown2),
                nat_repr(*L_s, shown3, sizeof shown3), nat_repr(e_z, shown4, sizeof shown4));
        return -1;
    }
    return 0;
}

