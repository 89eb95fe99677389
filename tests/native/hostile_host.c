/* hostile_host.c: one FMU driven with a hostile value from a C process, for the tests.
 *
 * usage: hostile_host LIBRARY RESOURCE_URI GUID VR VALUE POINT STEP
 * Instantiates the FMU, sets the Real with value reference VR to VALUE during initialisation (VR -1:
 * none), takes one step of 1 ms from t = 0, then one step from POINT by STEP (strtod: "nan", "1e300"
 * are read as such). Prints one JSON line with the status of each call (-1: not made, after a failed
 * one) and fmi2LastSuccessfulTime at the end [s]. Every log message goes to stderr. A C host cannot
 * interrupt a step: the test runs this under a timeout. Exit code 0 when the calls were made, 1 if a
 * function is missing.
 */
#include <stdio.h>
#include <stdlib.h>

#include "host_support.h"

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_URI GUID VR VALUE POINT STEP\n", argv[0]);
        return 2;
    }
    void *library = open_library(argv[1]);
    if (!library) return 1;
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode) LOAD(fmi2SetReal)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetRealStatus) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {host_logger, NULL, NULL, NULL, NULL};
    fmi2Component c = fmi2Instantiate("hostile", fmi2CoSimulation, argv[3], argv[2], &callbacks, fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 1;
    }
    long vr = strtol(argv[4], NULL, 10);
    fmi2Real value = strtod(argv[5], NULL), point = strtod(argv[6], NULL), step = strtod(argv[7], NULL);
    int set = -1, init = -1, first = -1, second = -1;
    fmi2Real last_time = -1.0;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    if (vr >= 0) {
        fmi2ValueReference reference = (fmi2ValueReference)vr;
        set = fmi2SetReal(c, &reference, 1, &value);
    }
    init = fmi2ExitInitializationMode(c);
    if (init == fmi2OK) first = fmi2DoStep(c, 0.0, 1e-3, fmi2True);
    if (first == fmi2OK) second = fmi2DoStep(c, point, step, fmi2True);
    if (init == fmi2OK) fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last_time);
    printf("{\"set\": %d, \"init\": %d, \"first\": %d, \"second\": %d, \"last_time\": %.17g}\n", set, init, first,
           second, last_time);
    fmi2FreeInstance(c);
    dlclose(library);
    return 0;
}
