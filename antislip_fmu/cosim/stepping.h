/*
 * The structures of the co-simulation master's C stepping loop (stepping.c) and its functions.
 *
 * antislip_fmu/cosim/kernel.py mirrors every structure here with ctypes and fills them;
 * tests/test_stepping_layout.py compiles this header and checks that mirror field by field (name,
 * offset, size and C type). Change a structure here and in the mirror together.
 *
 * FMI 2.0 types: fmi2Real is double, fmi2Integer and fmi2Boolean are int, fmi2Status is int.
 */

#ifndef ANTISLIP_COSIM_STEPPING_H
#define ANTISLIP_COSIM_STEPPING_H

#include <stddef.h>

/* fmi2SetReal/GetReal/... and fmi2DoStep, as untyped as the FMI headers allow. */
typedef int (*values_function)(void *component, const unsigned int *value_references, size_t count,
                               void *values);
typedef int (*do_step_function)(void *component, double time, double step, int no_set_state_prior);

enum { FMI_OK = 0, FMI_WARNING = 1 };

/* What one exchange operation does. */
enum { OP_COPY_REAL = 0, OP_COPY_INTEGER = 1, OP_CALL = 2 };

/* What ended a call of ks_run. */
enum { KS_DONE = 0, KS_THRESHOLD = 1, KS_FAILED = 2 };

/* Threshold comparisons, in the order of antislip_fmu.cosim.kernel.COMPARISONS. */
enum { CMP_GE = 0, CMP_LE = 1, CMP_GT = 2, CMP_LT = 3 };

/* One exchange operation: copy one value (gather an output into an input array), or one call. */
typedef struct {
    int kind;                 /* OP_COPY_REAL, OP_COPY_INTEGER or OP_CALL */
    int site;                 /* OP_CALL: index of the call site (status, warnings, profile) */
    values_function function; /* OP_CALL: fmi2SetXxx or fmi2GetXxx */
    void *component;          /* OP_CALL: the fmi2Component */
    const unsigned int *value_references;
    size_t count;
    void *target;             /* OP_CALL: the values array; copies: the destination element */
    const void *source;       /* copies: the source element */
} ks_op;

/* fmi2DoStep of one instance. */
typedef struct {
    do_step_function do_step;
    void *component;
    int site;
} ks_stepper;

/* One recorded column: row[column] = the value at source (an Integer or Boolean as a double). */
typedef struct {
    const void *source;
    int is_real;
    size_t column;
} ks_column;

/* A threshold event: fires (once) when `value <comparison> threshold`. */
typedef struct {
    const void *source;
    int is_real;
    int comparison;  /* CMP_* */
    double threshold;
    int pending;     /* 1 until it fires */
    int fired;       /* set to 1 by the point where it fired; the caller clears it */
} ks_threshold;

/* An external input sampled on a window of the grid: target = table[k - table_base] before the
 * external sets at point k. */
typedef struct {
    void *target;
    int is_real;
    const void *table;  /* doubles or ints, one per point of the window */
} ks_external;

/* Everything a run's loop needs; filled by the caller, read here (except the counters). */
typedef struct {
    const ks_op *exchange;
    size_t n_exchange;
    const ks_external *externals;
    size_t n_externals;
    const ks_op *external_sets;        /* the fmi2SetXxx calls of the external inputs */
    size_t n_external_sets;
    const unsigned char *external_changes;  /* per point of the window: set the external inputs at k */
    long long table_base;       /* communication point of the window's first entry */
    const ks_stepper *steppers;
    size_t n_steppers;
    const ks_column *columns;
    size_t n_columns;
    ks_threshold *thresholds;
    size_t n_thresholds;
    double *rows;          /* the record buffer, row_width doubles per row */
    size_t row_width;
    long long row_base;         /* communication point of rows[0] */
    double start;          /* t_0 [s] */
    double step;           /* h [s] */
    long long n_steps;
    int profile;           /* time every FMI call into site_seconds and site_calls */
    double *site_seconds;  /* per call site */
    long long *site_calls;      /* per call site */
    long long *site_warnings;   /* per call site: fmi2Warning statuses */
} ks_kernel;

/* How ks_run, ks_exchange or ks_set_externals ended. */
typedef struct {
    int reason;  /* KS_DONE, KS_THRESHOLD or KS_FAILED */
    long long k; /* KS_DONE: the next point to run; otherwise the point where it stopped */
    int site;    /* KS_FAILED: the call site */
    int status;  /* KS_FAILED: the fmi2Status returned */
} ks_outcome;

/* Run the communication points k_begin .. k_end - 1 (see stepping.c). */
void ks_run(ks_kernel *kernel, long long k_begin, long long k_end, int from_step, ks_outcome *out);
/* Run one list of exchange operations (the initialization exchange). */
void ks_exchange(ks_kernel *kernel, const ks_op *ops, size_t n, ks_outcome *out);
/* Set the external inputs to their values at point k. */
void ks_set_externals(ks_kernel *kernel, long long k, ks_outcome *out);
/* Mean seconds of one empty timed interval of the profile. */
double ks_timer_overhead(long long repeats);
/* sizeof of each structure, in the order ks_op, ks_stepper, ks_column, ks_threshold, ks_external,
 * ks_kernel, ks_outcome. */
void ks_layout(size_t sizes[7]);

#endif
