/*
 * The co-simulation master's stepping loop in C.
 *
 * Between two FMI calls of a run there is nothing left for Python to decide: the exchange plan
 * (which output goes to which input, in which order, read into which buffer) is fixed once the
 * FMUs are instantiated. This file runs that plan for a range of communication points: per point
 * the external inputs that change there, the exchange (copies between preallocated buffers and
 * fmi2Set/Get calls), one recorded row, the threshold checks, then fmi2DoStep of every FMU. It
 * returns to Python when the range is done, when a threshold fires, or when an FMI call fails;
 * timed events, Python-callable inputs, progress, Ctrl-C, streaming and error messages stay in
 * Python (antislip_fmu/cosim/kernel.py builds the structures below with ctypes and documents the
 * semantics; antislip_fmu/cosim/master.py drives it). The structures are in stepping.h.
 *
 * The functions are called through ctypes with the GIL held (ctypes.PYFUNCTYPE): an FMU whose code
 * is Python (as this project's are) then takes the GIL it already has, which costs next to nothing.
 * Nothing here calls Python or allocates memory; all arrays belong to the caller.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "stepping.h"

#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

/* A monotonic clock [s] for the profile. */
static double now_seconds(void)
{
#ifdef _WIN32
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

/* Count a warning and pass on; record any worse status in `out` and return it. */
static int checked(ks_kernel *kernel, int site, int status, ks_outcome *out)
{
    if (status == FMI_OK)
        return 0;
    if (status == FMI_WARNING) {
        kernel->site_warnings[site] += 1;
        return 0;
    }
    out->reason = KS_FAILED;
    out->site = site;
    out->status = status;
    return status;
}

/* Profile: one call of `site` that started at `started` (now_seconds) has returned. */
static void timed(ks_kernel *kernel, int site, double started)
{
    kernel->site_seconds[site] += now_seconds() - started;
    kernel->site_calls[site] += 1;
}

/* Run `n` operations; nonzero (with `out` filled) when a call failed. */
static int run_ops(ks_kernel *kernel, const ks_op *ops, size_t n, ks_outcome *out)
{
    for (size_t i = 0; i < n; ++i) {
        const ks_op *op = &ops[i];
        if (op->kind == OP_COPY_REAL) {
            *(double *)op->target = *(const double *)op->source;
        } else if (op->kind == OP_COPY_INTEGER) {
            *(int *)op->target = *(const int *)op->source;
        } else {
            double started = kernel->profile ? now_seconds() : 0.0;
            int status = op->function(op->component, op->value_references, op->count, op->target);
            if (kernel->profile)
                timed(kernel, op->site, started);
            if (checked(kernel, op->site, status, out))
                return 1;
        }
    }
    return 0;
}

static double value_at(const void *source, int is_real)
{
    return is_real ? *(const double *)source : (double)*(const int *)source;
}

/* Copy the external inputs' values at point k from their tables, then set them. */
static int set_externals(ks_kernel *kernel, long long k, ks_outcome *out)
{
    for (size_t i = 0; i < kernel->n_externals; ++i) {
        const ks_external *e = &kernel->externals[i];
        if (e->is_real)
            *(double *)e->target = ((const double *)e->table)[k - kernel->table_base];
        else
            *(int *)e->target = ((const int *)e->table)[k - kernel->table_base];
    }
    return run_ops(kernel, kernel->external_sets, kernel->n_external_sets, out);
}

/* Mark the pending thresholds that hold now as fired; 1 if any did. */
static int thresholds_fire(ks_kernel *kernel)
{
    int any = 0;
    for (size_t i = 0; i < kernel->n_thresholds; ++i) {
        ks_threshold *th = &kernel->thresholds[i];
        if (!th->pending)
            continue;
        double value = value_at(th->source, th->is_real);
        int holds = th->comparison == CMP_GE ? value >= th->threshold
                  : th->comparison == CMP_LE ? value <= th->threshold
                  : th->comparison == CMP_GT ? value > th->threshold
                  : value < th->threshold;
        if (holds) {
            th->pending = 0;
            th->fired = 1;
            any = 1;
        }
    }
    return any;
}

/*
 * Run the communication points k_begin .. k_end - 1 (all within the external inputs' window and the
 * record buffer). At each point k: the external inputs if they change at k (k >= 1; at t_0 the caller sets them with ks_set_externals), the exchange, the row
 * (rows[k - row_base]), the thresholds (if one fires: return KS_THRESHOLD at k before its doStep),
 * then fmi2DoStep(t_k, h) of every FMU, except at the last point n_steps. With `from_step`, the
 * first point starts at its doStep (its exchange and row were done by the call that stopped there).
 */
void ks_run(ks_kernel *kernel, long long k_begin, long long k_end, int from_step, ks_outcome *out)
{
    out->reason = KS_DONE;
    for (long long k = k_begin; k < k_end; ++k) {
        out->k = k;
        if (!(from_step && k == k_begin)) {
            if (k > 0 && kernel->external_changes != NULL && kernel->external_changes[k - kernel->table_base]
                    && set_externals(kernel, k, out))
                return;
            if (run_ops(kernel, kernel->exchange, kernel->n_exchange, out))
                return;
            double *row = kernel->rows + (size_t)(k - kernel->row_base) * kernel->row_width;
            for (size_t c = 0; c < kernel->n_columns; ++c)
                row[kernel->columns[c].column] = value_at(kernel->columns[c].source, kernel->columns[c].is_real);
            if (kernel->n_thresholds && thresholds_fire(kernel)) {
                out->reason = KS_THRESHOLD;
                return;
            }
        }
        if (k >= kernel->n_steps)
            break;  /* the last point has no step after it */
        double t = kernel->start + (double)k * kernel->step;
        for (size_t s = 0; s < kernel->n_steppers; ++s) {
            const ks_stepper *st = &kernel->steppers[s];
            double started = kernel->profile ? now_seconds() : 0.0;
            int status = st->do_step(st->component, t, kernel->step, 1);
            if (kernel->profile)
                timed(kernel, st->site, started);
            if (checked(kernel, st->site, status, out))
                return;
        }
    }
    out->k = k_end;
}

/* Run one list of exchange operations (the initialization exchange). */
void ks_exchange(ks_kernel *kernel, const ks_op *ops, size_t n, ks_outcome *out)
{
    out->reason = KS_DONE;
    out->k = 0;
    run_ops(kernel, ops, n, out);
}

/* Set the external inputs to their values at point k (used for t_0, in initialization mode). */
void ks_set_externals(ks_kernel *kernel, long long k, ks_outcome *out)
{
    out->reason = KS_DONE;
    out->k = k;
    set_externals(kernel, k, out);
}

/* Mean seconds of one empty timed interval (the profile's own cost inside each timed call). */
double ks_timer_overhead(long long repeats)
{
    double total = 0.0;
    for (long long i = 0; i < repeats; ++i) {
        double started = now_seconds();
        total += now_seconds() - started;
    }
    return repeats > 0 ? total / (double)repeats : 0.0;
}

/* sizeof of each structure, so the ctypes mirror can be checked against this build. */
void ks_layout(size_t sizes[7])
{
    sizes[0] = sizeof(ks_op);
    sizes[1] = sizeof(ks_stepper);
    sizes[2] = sizeof(ks_column);
    sizes[3] = sizeof(ks_threshold);
    sizes[4] = sizeof(ks_external);
    sizes[5] = sizeof(ks_kernel);
    sizes[6] = sizeof(ks_outcome);
}

/* The module only publishes the functions' addresses; Python calls them through ctypes. */
static int add_address(PyObject *module, const char *name, void *address)
{
    PyObject *value = PyLong_FromVoidPtr(address);
    if (value == NULL)
        return -1;
    int result = PyModule_AddObject(module, name, value);
    if (result < 0)
        Py_DECREF(value);
    return result;
}

static struct PyModuleDef stepping_module = {
    PyModuleDef_HEAD_INIT, "_stepping",
    "Addresses of the C stepping loop's functions (see antislip_fmu.cosim.kernel).", -1, NULL,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__stepping(void)
{
    PyObject *module = PyModule_Create(&stepping_module);
    if (module == NULL)
        return NULL;
    if (add_address(module, "run", (void *)ks_run) < 0 || add_address(module, "exchange", (void *)ks_exchange) < 0
            || add_address(module, "set_externals", (void *)ks_set_externals) < 0
            || add_address(module, "timer_overhead", (void *)ks_timer_overhead) < 0
            || add_address(module, "layout", (void *)ks_layout) < 0) {
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
