/* The virtual DAQ natively: the master's side as a table component, and the loop of the
 * virtual-DAQ process (cosim_master/hil/virtual/process.py and signal_path.py do the same
 * in Python; the two are bit-identical). */
#define _GNU_SOURCE
#include "kernel.h"

#include <math.h>
#include <poll.h>
#include <string.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>
#include <linux/futex.h>

static int64_t load(const int64_t *p) { return __atomic_load_n(p, __ATOMIC_ACQUIRE); }
static void store(int64_t *p, int64_t v) { __atomic_store_n(p, v, __ATOMIC_RELEASE); }

static void futex_wake(int32_t *word)
{
    syscall(SYS_futex, word, FUTEX_WAKE, 1, NULL, NULL, 0);
}

static void futex_wait(int32_t *word, int32_t expected, double timeout)
{
    struct timespec ts;
    ts.tv_sec = (time_t)timeout;
    ts.tv_nsec = (long)((timeout - (double)ts.tv_sec) * 1e9);
    syscall(SYS_futex, word, FUTEX_WAIT, expected, &ts, NULL, 0);
}

static int vdaq_fail(ck_run *r, ck_component *c, ck_vdaq *d, int why)
{
    d->failure = why;
    r->event = CK_EV_STATUS;
    r->where_component = c->index;
    r->where_call = CK_CALL_CALLBACK;
    r->status = 3;  /* fmi2Error */
    return CK_EV_STATUS;
}

/* -- master side ------------------------------------------------------------------- */

/* As SimDaq.read + DaqComponent.read_outputs: the sample of this step into the bus. */
int ck_vdaq_read(ck_run *r, ck_component *c)
{
    ck_vdaq *d = (ck_vdaq *)c->instance;
    double *bus = r->bus;
    int64_t want = d->k + 1;
    int32_t i;
    if (load(&d->header[CK_WATCHDOG]))
        return vdaq_fail(r, c, d, CK_VDAQ_WATCHDOG);
    if (load(&d->header[CK_SAMPLE]) != want) {
        double t0 = ck_monotonic();
        uint64_t spins = 0;
        while (load(&d->header[CK_SAMPLE]) != want) {
            if ((++spins & 0x7FF) == 0) {
                struct pollfd pfd = {d->conn_fd, POLLIN, 0};
                /* The process writes to its pipe only when it failed, or it closed. */
                if (d->conn_fd >= 0 && poll(&pfd, 1, 0) > 0)
                    return vdaq_fail(r, c, d, CK_VDAQ_GONE);
                if (ck_monotonic() - t0 > d->answer_timeout)
                    return vdaq_fail(r, c, d, CK_VDAQ_TIMEOUT);
                if (load(&d->header[CK_WATCHDOG]))
                    return vdaq_fail(r, c, d, CK_VDAQ_WATCHDOG);
            }
        }
    }
    for (i = 0; i < d->n_in; i++)
        d->sample_copy[i] = d->sample[i];
    for (i = 0; i < d->n_ai; i++)
        bus[d->ai_slot[i]] = d->sample_copy[d->ai_index[i]];
    if (d->lateness_slot >= 0)
        bus[d->lateness_slot] = r->pacer ? r->pacer->last_lateness : 0.0;
    {
        int64_t misses = load(&d->header[CK_MISSES]);
        if (d->misses_slot >= 0)
            bus[d->misses_slot] = (double)misses;
        if (d->stop_after >= 0) {
            if (d->steps < d->warmup) {
                d->warmup_misses = misses;
            } else {
                /* Only the misses after the warm-up count towards the run in a row. */
                int64_t run = load(&d->header[CK_RUN]);
                int64_t since = misses - d->warmup_misses;
                if (since < run) run = since;
                if (run >= d->stop_after) {
                    d->failure_run = run;
                    return vdaq_fail(r, c, d, CK_VDAQ_POLICY);
                }
            }
        }
    }
    d->steps++;
    return 0;
}

/* As DaqComponent.write_inputs + SimDaq.write: this step's command, published. */
int ck_vdaq_write(ck_run *r, ck_component *c)
{
    ck_vdaq *d = (ck_vdaq *)c->instance;
    const double *bus = r->bus;
    int32_t i;
    for (i = 0; i < d->n_cmd; i++)
        d->command_copy[d->cmd_index[i]] = bus[d->in_slot[i]];
    for (i = 0; i < d->n_out; i++)
        d->command[i] = d->command_copy[i];
    d->k++;
    store(&d->header[CK_CMD], d->k);  /* after the values: it publishes them */
    __atomic_store_n(d->word, (int32_t)(d->k & 0x7FFFFFFF), __ATOMIC_RELEASE);
    if (load(&d->header[CK_WAITING]))
        futex_wake(d->word);
    return 0;
}

int ck_vdaq_step(ck_run *r, ck_component *c, double h)
{
    ck_vdaq *d = (ck_vdaq *)c->instance;
    /* The DAQ's clock runs at its own step: the master must ask for that one. */
    if (h != d->step_size && !(fabs(h - d->step_size) <= 1e-12 * fmax(fabs(h), fabs(d->step_size))))
        return vdaq_fail(r, c, d, CK_VDAQ_STEP_SIZE);
    return 0;
}

/* -- the process's loop ---------------------------------------------------------------- */

/* As signal_path.Converter.__call__ (round half to even, as Python's round). */
static double convert(ck_converter *cv, double value, double noise_volts)
{
    double v = (value - cv->offset) / cv->scale + noise_volts;
    if (v < cv->low) {
        v = cv->low;
        cv->saturated++;
    } else if (v > cv->high) {
        v = cv->high;
        cv->saturated++;
    }
    if (cv->lsb != 0.0) {
        v = cv->low + nearbyint((v - cv->low) / cv->lsb) * cv->lsb;
        if (v > cv->top) v = cv->top;
    }
    return cv->scale * v + cv->offset;
}

/* One step: latch the command (unless late), latency, plant, ADC (VirtualDaq.step). */
static int step_daq(ck_serve *s, int late)
{
    ck_run *pr = s->plant;
    double *applied = s->applied;
    int32_t i;
    if (late) {
        s->late_steps++;
        for (i = 0; i < s->n_dac; i++) applied[i] = s->dac[i];  /* the previous register */
    }
    for (i = 0; i < s->n_out; i++) {
        int32_t j = s->written_index[i];
        s->dac[j] = convert(&s->dac_conv[j], s->command[i], 0.0);
    }
    if (!late)
        for (i = 0; i < s->n_dac; i++) applied[i] = s->dac[i];
    if (s->latency) {
        double *row = s->pipeline + (int64_t)s->pipe_head * s->n_dac;
        for (i = 0; i < s->n_dac; i++) {
            double old = row[i];
            row[i] = applied[i];
            applied[i] = old;
        }
        s->pipe_head = (s->pipe_head + 1) % s->latency;
    }
    /* The plant, as plants._FmuPlant.step: inputs, step (plant, then Z), outputs. */
    for (i = 0; i < s->n_plant_in; i++)
        pr->bus[s->plant_in_slot[i]] = applied[s->plant_from_dac[i]];
    {
        double t = s->t0 + (double)s->plant_k * s->h;
        ck_component *plant = &pr->components[0];
        if (ck_write_inputs(pr, plant)) return CK_SERVE_PLANT;
        if (s->has_z && ck_write_inputs(pr, &pr->components[1])) return CK_SERVE_PLANT;
        if (ck_do_step(pr, plant, t, s->h)) return CK_SERVE_PLANT;
        if (s->has_z && ck_do_step(pr, &pr->components[1], t, s->h)) return CK_SERVE_PLANT;
        s->plant_k++;
        if (ck_read_outputs(pr, plant)) return CK_SERVE_PLANT;
        if (s->has_z && ck_read_outputs(pr, &pr->components[1])) return CK_SERVE_PLANT;
    }
    s->steps++;
    if (s->sigma) {
        const double *z;
        if (s->normal_rows == 0) return CK_SERVE_NOISE;  /* cannot happen: checked before */
        s->normal_rows--;
        z = s->normals + s->normal_rows * s->n_in;
        for (i = 0; i < s->n_in; i++)
            s->sample[i] = convert(&s->adc_conv[i], pr->bus[s->adc_slot[i]], s->sigma[i] * z[i]);
    } else {
        for (i = 0; i < s->n_in; i++)
            s->sample[i] = convert(&s->adc_conv[i], pr->bus[s->adc_slot[i]], 0.0);
    }
    return 0;
}

static void safe_registers(ck_serve *s)
{
    int32_t i;
    for (i = 0; i < s->n_dac; i++)
        if (!isnan(s->safe_value[i]))
            s->dac[i] = convert(&s->dac_conv[i], s->safe_value[i], 0.0);
}

/* As process._run: wait for each command, step, publish; return for control. */
int ck_vdaq_serve(ck_serve *s)
{
    int64_t *header = s->header;
    double last_check = ck_monotonic();
    for (;;) {
        int64_t want = s->k + 1;
        if (s->sigma && s->normal_rows == 0)
            return CK_SERVE_NOISE;
        if (load(&header[CK_CMD]) != want && !load(&header[CK_REQUEST])) {
            uint64_t spins = 0;
            double t_wait = ck_monotonic(), prev = t_wait;
            while (load(&header[CK_CMD]) != want && !load(&header[CK_REQUEST])) {
                double now;
                int64_t ping = load(&header[CK_PING]);
                if (ping != s->pong) {  /* a warm-up round trip: answer, nothing else */
                    s->pong = ping;
                    store(&header[CK_PONG], ping);
                }
                if ((++spins & 0xFF) != 0) continue;
                now = ck_monotonic();
                /* A gap in the spin loop: the scheduler took the core away; spinning
                 * starves the master on this machine, so sleep at once for a while. */
                if (now - prev > s->preempted && s->spin_now != 0.0) {
                    s->spin_now = 0.0;
                    s->calm_until = s->k + s->backoff_steps;
                }
                prev = now;
                if (s->watchdog > 0.0 && s->last_command > 0.0 && !s->safe &&
                        now - s->last_command > s->watchdog) {
                    /* No command within the watchdog time: outputs to the safe state, as
                     * a hardware watchdog does; the master learns it from the header. */
                    safe_registers(s);
                    s->safe = 1;
                    store(&header[CK_WATCHDOG], 1);
                }
                if (now - t_wait > s->spin_now) {
                    int32_t expected = __atomic_load_n(s->word, __ATOMIC_ACQUIRE);
                    store(&header[CK_WAITING], 1);
                    if (load(&header[CK_CMD]) != want && !load(&header[CK_REQUEST]))
                        futex_wait(s->word, expected, s->futex_timeout);
                    store(&header[CK_WAITING], 0);
                    prev = ck_monotonic();
                }
                if (now - last_check > s->parent_check) {
                    last_check = now;
                    if (getppid() != s->parent)
                        return CK_SERVE_PARENT_GONE;  /* Python makes safe and leaves */
                }
            }
        }
        if (load(&header[CK_CMD]) != want)
            return CK_SERVE_REQUEST;  /* a control message waits on the pipe */
        if (!s->safe) {
            double arrived = ck_monotonic();
            double origin = s->values[CK_ORIGIN];
            /* The command of step k is due by the sample instant k plus the deadline. */
            int late = origin != 0.0 &&
                arrived > origin + (double)s->k * s->values[CK_PERIOD] + s->values[CK_DEADLINE];
            int ev;
            s->last_command = arrived;
            if ((ev = step_daq(s, late)))
                return ev;
            if (late) {
                s->misses++;
                s->run++;
                store(&header[CK_MISSES], s->misses);
            } else {
                s->run = 0;
            }
            store(&header[CK_RUN], s->run);
        }
        s->k = want;
        store(&header[CK_SAMPLE], s->k + 1);  /* after the sample: it publishes it */
        if (s->k == s->calm_until)
            s->spin_now = s->spin;
    }
}

/* -- the paced warm-up ------------------------------------------------------------------ */

int ck_warmup(ck_warm *w)
{
    ck_run r;
    memset(&r, 0, sizeof r);
    r.pacer = w->pacer;
    w->failed = 0;
    for (r.k = 0; r.k < w->n; r.k++) {
        ck_pace(&r);
        if (w->header) {
            int64_t n = r.k + 1;
            double t0;
            uint64_t spins = 0;
            store(&w->header[CK_PING], n);
            __atomic_store_n(w->word, (int32_t)(n & 0x7FFFFFFF), __ATOMIC_RELEASE);
            if (load(&w->header[CK_WAITING]))
                futex_wake(w->word);
            t0 = ck_monotonic();
            while (load(&w->header[CK_PONG]) != n) {
                if ((++spins & 0x7FF) == 0 && ck_monotonic() - t0 > w->answer_timeout) {
                    w->failed = 1;
                    w->done = r.k;
                    return 1;
                }
            }
        }
    }
    w->done = r.k;
    return 0;
}
