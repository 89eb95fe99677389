/* cycles_host.c: instantiate/free cycles of one FMU in one C process, for the tests.
 *
 * usage: cycles_host LIBRARY RESOURCE_URI GUID CYCLES WARMUP
 * Loads the library once; CYCLES times: instantiate, set up, initialise, 5 steps of 1 ms,
 * terminate, free. Prints one JSON line: resident memory [KiB] after WARMUP cycles and at the end,
 * and the number of open file descriptors after the first cycle and at the end. Exit code 1 on any
 * FMI failure.
 */
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "host_support.h"

static long resident_kib(void) {
    long pages = 0, resident = 0;
    FILE *statm = fopen("/proc/self/statm", "r");
    if (statm) {
        if (fscanf(statm, "%ld %ld", &pages, &resident) != 2) resident = -1;
        fclose(statm);
    }
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

static int open_descriptors(void) {
    int count = 0;
    DIR *folder = opendir("/proc/self/fd");
    if (!folder) return -1;
    for (struct dirent *entry; (entry = readdir(folder));) count += entry->d_name[0] != '.';
    closedir(folder);
    return count - 1; /* the folder's own descriptor */
}

#define CHECK(call) if ((call) > fmi2Warning) { fprintf(stderr, "%s failed in cycle %d\n", #call, cycle); return 1; }

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_URI GUID CYCLES WARMUP\n", argv[0]);
        return 2;
    }
    void *library = open_library(argv[1]);
    if (!library) return 1;
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {host_logger, NULL, NULL, NULL, NULL};
    int cycles = atoi(argv[4]), warmup = atoi(argv[5]), first_fds = -1;
    long warm_rss = -1;
    for (int cycle = 0; cycle < cycles; cycle++) {
        fmi2Component c = fmi2Instantiate("cycle", fmi2CoSimulation, argv[3], argv[2], &callbacks, fmi2False, fmi2False);
        if (!c) {
            fprintf(stderr, "fmi2Instantiate returned NULL in cycle %d\n", cycle);
            return 1;
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
        CHECK(fmi2EnterInitializationMode(c))
        CHECK(fmi2ExitInitializationMode(c))
        for (int k = 0; k < 5; k++) CHECK(fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True))
        CHECK(fmi2Terminate(c))
        fmi2FreeInstance(c);
        if (cycle == 0) first_fds = open_descriptors();
        if (cycle + 1 == warmup) warm_rss = resident_kib();
    }
    printf("{\"rss_after_warmup_kib\": %ld, \"rss_end_kib\": %ld, \"fds_after_first\": %d, \"fds_end\": %d}\n",
           warm_rss, resident_kib(), first_fds, open_descriptors());
    dlclose(library);
    return 0;
}
