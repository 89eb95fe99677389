/* fmu_host.c: a minimal non-Python FMI 2.0 Co-Simulation host, for the tests.
 *
 * usage: fmu_host LIBRARY RESOURCE_URI GUID STEPS STEP_SIZE [VR ...]
 * Loads the FMU's shared library with dlopen, instantiates it, steps it STEPS times by STEP_SIZE
 * seconds from t = 0, prints "vr=value" for each Real value reference given, terminates, frees
 * and unloads it. It also prints "first_step_s=..." the wall time from the call of fmi2Instantiate
 * to the return of the first fmi2DoStep [s] (with the start of the FMU's Python runtime, if it
 * starts one). Every log message goes to stderr. Exit code 0 on success, 1 on any FMI failure.
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "host_support.h"

#define CHECK(call) if ((call) > fmi2Warning) { fprintf(stderr, "%s failed\n", #call); return 1; }

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_URI GUID STEPS STEP_SIZE [VR ...]\n", argv[0]);
        return 2;
    }
    void *library = open_library(argv[1]);
    if (!library) return 1;
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {host_logger, NULL, NULL, NULL, NULL};
    struct timespec start, first_step;
    clock_gettime(CLOCK_MONOTONIC, &start);
    fmi2Component instance = fmi2Instantiate("host", fmi2CoSimulation, argv[3], argv[2], &callbacks,
                                             fmi2False, fmi2False);
    if (!instance) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 1;
    }
    long steps = atol(argv[4]);
    double h = atof(argv[5]);
    CHECK(fmi2SetupExperiment(instance, fmi2False, 0.0, 0.0, fmi2True, steps * h))
    CHECK(fmi2EnterInitializationMode(instance))
    CHECK(fmi2ExitInitializationMode(instance))
    for (long k = 0; k < steps; k++) {
        CHECK(fmi2DoStep(instance, k * h, h, fmi2True))
        if (k == 0) {
            clock_gettime(CLOCK_MONOTONIC, &first_step);
            printf("first_step_s=%.6f\n", (double)(first_step.tv_sec - start.tv_sec) +
                                             1e-9 * (double)(first_step.tv_nsec - start.tv_nsec));
        }
    }
    for (int a = 6; a < argc; a++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[a], NULL, 10);
        fmi2Real value;
        CHECK(fmi2GetReal(instance, &vr, 1, &value))
        printf("%u=%.17g\n", vr, value);
    }
    CHECK(fmi2Terminate(instance))
    fmi2FreeInstance(instance);
    dlclose(library);
    return 0;
}
