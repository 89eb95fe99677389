/* host_support.h: what the project's small C hosts share (fmu_host.c, bench/native/fmi_call_cost.c).
 *
 * A logger that prints every message to stderr, and LOAD(name), which declares the FMI function
 * `name` from the shared library `library` (dlsym) or makes main() return 1 if it is missing.
 */
#ifndef ANTISLIP_HOST_SUPPORT_H
#define ANTISLIP_HOST_SUPPORT_H

#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>

#include "fmi2Functions.h"

static void host_logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    (void)environment;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s|%d|%s] ", instance, (int)status, category);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

/* dlopen an FMU's library, or print why not and return NULL. */
static void *open_library(const char *path) {
    void *library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!library) fprintf(stderr, "dlopen: %s\n", dlerror());
    return library;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(library, #name); \
    if (!name) { fprintf(stderr, "missing symbol %s\n", #name); return 1; }

#endif
