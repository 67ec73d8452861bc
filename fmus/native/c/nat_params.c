/*
 * nat_params.c - checked parameter values, refused with the messages of the Python
 * wrappers (Parameter.check in es_controller_fmu/param_spec.py): a parameter is checked
 * when the model reads it, so a parameter the settings do not use (a grating parameter
 * with sample = bent_plane) is not checked, as in Python.
 *
 * Every function returns 0 for a good value and -1 for a bad one; with report != 0 the
 * refusal is sent to the FMI logger, naming the FMU and the parameter.
 */

/* " um" for a unit worth printing after a bound, "" for none or "1". */
static const char *nat_unit_suffix(const NatParameter *p, char *buf, size_t size) {
    if (p->unit == NULL || strcmp(p->unit, "1") == 0) return "";
    snprintf(buf, size, " %s", p->unit);
    return buf;
}

/* The bounds of a Real or Integer parameter, with Python's messages. */
static int nat_check_bounds(const NatInstance *inst, const NatParameter *p, double x,
                            const char *shown, int report) {
    char unit[64];
    if (p->has_low && (x < p->low || (p->low_open && x == p->low))) {
        if (report)
            nat_log(inst, fmi2Error, "%s: parameter '%s' must be %s %g%s, got %s",
                    NAT_MODEL_IDENTIFIER, p->name, p->low_open ? ">" : ">=", p->low,
                    nat_unit_suffix(p, unit, sizeof unit), shown);
        return -1;
    }
    if (p->has_high && (x > p->high || (p->high_open && x == p->high))) {
        if (report)
            nat_log(inst, fmi2Error, "%s: parameter '%s' must be %s %g%s, got %s",
                    NAT_MODEL_IDENTIFIER, p->name, p->high_open ? "<" : "<=", p->high,
                    nat_unit_suffix(p, unit, sizeof unit), shown);
        return -1;
    }
    return 0;
}

/* A Real parameter: finite and within its bounds. */
NAT_MAYBE_UNUSED static int nat_real(const NatInstance *inst, const NatValues *v, int index, int report,
                    double *out) {
    const NatParameter *p = &NAT_PARAMETERS[index];
    double x = v->r[p->slot];
    char shown[40];
    nat_repr(x, shown, sizeof shown);
    if (!isfinite(x)) {
        if (report)
            nat_log(inst, fmi2Error, "%s: parameter '%s' must be finite, got %s",
                    NAT_MODEL_IDENTIFIER, p->name, shown);
        return -1;
    }
    if (nat_check_bounds(inst, p, x, shown, report)) return -1;
    *out = x;
    return 0;
}

/* An Integer parameter within its bounds. */
NAT_MAYBE_UNUSED static int nat_integer(const NatInstance *inst, const NatValues *v, int index, int report,
                       int *out) {
    const NatParameter *p = &NAT_PARAMETERS[index];
    int n = v->i[p->slot];
    char shown[24];
    snprintf(shown, sizeof shown, "%d", n);
    if (nat_check_bounds(inst, p, (double)n, shown, report)) return -1;
    *out = n;
    return 0;
}

/* A Boolean parameter (nothing to check). */
NAT_MAYBE_UNUSED static int nat_boolean(const NatValues *v, int index) {
    return v->b[NAT_PARAMETERS[index].slot] != fmi2False;
}

/* A String parameter with leading and trailing white space removed (as Python's strip). */
static void nat_stripped(const char *text, char *out, size_t size) {
    const char *end = text + strlen(text);
    while (*text == ' ' || (*text >= '\t' && *text <= '\r')) ++text;
    while (end > text && (end[-1] == ' ' || (end[-1] >= '\t' && end[-1] <= '\r'))) --end;
    size_t n = (size_t)(end - text) < size - 1 ? (size_t)(end - text) : size - 1;
    memcpy(out, text, n);
    out[n] = '\0';
}

/* A String parameter that must be one of its choices: *out is the index of the choice. */
NAT_MAYBE_UNUSED static int nat_choice(const NatInstance *inst, const NatValues *v, int index, int report,
                      int *out) {
    const NatParameter *p = &NAT_PARAMETERS[index];
    char text[NAT_STRLEN];
    nat_stripped(v->s[p->slot], text, sizeof text);
    for (int k = 0; k < p->n_choices; ++k) {
        if (strcmp(text, p->choices[k]) == 0) {
            *out = k;
            return 0;
        }
    }
    if (report)
        nat_log(inst, fmi2Error, "%s: parameter '%s' must be one of %s, got '%s'",
                NAT_MODEL_IDENTIFIER, p->name, p->choices_text, v->s[p->slot]);
    return -1;
}
