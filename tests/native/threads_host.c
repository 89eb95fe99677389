/* threads_host.c: FMUs instantiated at the same moment from several threads, for the tests.
 *
 * usage: threads_host [-n CYCLES] LIBRARY RESOURCE_URI GUID [LIBRARY RESOURCE_URI GUID ...]
 * Each FMU gets a thread; the threads wait at a barrier, then each instantiates its FMU, steps it
 * 20 times by 1 ms, terminates and frees it, CYCLES times (default 1). Prints "ok N" with the
 * number of threads that succeeded; exit code 0 only when all did.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host_support.h"

typedef struct {
    const char *library, *resources, *guid;
    int cycles, ok;
} Job;

static pthread_barrier_t start_together;

static void *run(void *argument) {
    Job *job = argument;
    void *library = open_library(job->library);
    pthread_barrier_wait(&start_together);
    if (!library) return NULL;
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)dlsym(library, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(library, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)dlsym(library, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = (fmi2ExitInitializationModeTYPE *)dlsym(library, "fmi2ExitInitializationMode");
    fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(library, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)dlsym(library, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)dlsym(library, "fmi2FreeInstance");
    fmi2CallbackFunctions callbacks = {host_logger, NULL, NULL, NULL, NULL};
    int ok = 1;
    for (int cycle = 0; ok && cycle < job->cycles; cycle++) {
        fmi2Component c = instantiate("thread", fmi2CoSimulation, job->guid, job->resources, &callbacks, fmi2False,
                                      fmi2False);
        if (!c) return NULL;
        ok = setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK && enter(c) == fmi2OK && exit_init(c) == fmi2OK;
        for (int k = 0; ok && k < 20; k++) ok = step(c, k * 1e-3, 1e-3, fmi2True) == fmi2OK;
        ok = ok && terminate(c) == fmi2OK;
        free_instance(c);
    }
    job->ok = ok;
    return NULL;
}

int main(int argc, char **argv) {
    int cycles = 1, first = 1;
    if (argc > 2 && strcmp(argv[1], "-n") == 0) {
        cycles = atoi(argv[2]);
        first = 3;
    }
    int n = (argc - first) / 3;
    if (n < 1 || (argc - first) % 3 != 0 || n > 16 || cycles < 1) {
        fprintf(stderr, "usage: %s [-n CYCLES] LIBRARY RESOURCE_URI GUID [LIBRARY RESOURCE_URI GUID ...] (at most 16)\n",
                argv[0]);
        return 2;
    }
    Job jobs[16];
    pthread_t threads[16];
    pthread_barrier_init(&start_together, NULL, (unsigned)n);
    for (int k = 0; k < n; k++) {
        jobs[k] = (Job){argv[first + 3 * k], argv[first + 1 + 3 * k], argv[first + 2 + 3 * k], cycles, 0};
        pthread_create(&threads[k], NULL, run, &jobs[k]);
    }
    int succeeded = 0;
    for (int k = 0; k < n; k++) {
        pthread_join(threads[k], NULL);
        succeeded += jobs[k].ok;
    }
    printf("ok %d\n", succeeded);
    return succeeded == n ? 0 : 1;
}
