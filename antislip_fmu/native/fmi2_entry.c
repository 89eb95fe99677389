/* fmi2_entry.c: the library a host loads, binaries/linux64/<model>.so.
 *
 * It has no Python dependency, so a host without Python (a C or C++ importer, a compliance checker,
 * the ecos program, OMSimulator) can load it on a machine without Python. At the first
 * fmi2Instantiate it makes sure an interpreter runs, then loads the FMU's layer (fmi2_layer.c, in
 * <model>/layer.so), whose Python symbols bind to that interpreter, and hands it every FMI call:
 *   - shared runtime: the process already runs Python (FMPy, ecospy, libcosimpy, this project's
 *     master): the layer uses the host's interpreter, whatever its version (3.10 and newer), and no
 *     second libpython is loaded;
 *   - bundled runtime: no interpreter runs: runtime.so starts the one the FMU carries
 *     (<model>/pythonX.Y/), isolated from any Python the machine may have.
 * The layer stays loaded while an instance of this FMU exists (or is being created) and is unloaded
 * with the last one.
 * Errors of this stage (a runtime that cannot start, a layer that cannot load) reach the host's
 * logger and make fmi2Instantiate return NULL.
 */
#define _GNU_SOURCE /* dladdr, RTLD_DEFAULT */
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "elf_check.h"
#include "fmi2Functions.h"
#include "layer.h"
#include "log_text.h"

#define MESSAGE_SIZE 4096

/* Every FMI 2.0 Co-Simulation function that takes an instance: X(name, parameters, arguments). */
#define INSTANCE_FUNCTIONS(X) \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]), \
      (c, on, n, categories)) \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean has_tolerance, fmi2Real tolerance, fmi2Real start, \
                            fmi2Boolean has_stop, fmi2Real stop), (c, has_tolerance, tolerance, start, has_stop, stop)) \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c)) \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c)) \
    X(fmi2Terminate, (fmi2Component c), (c)) \
    X(fmi2Reset, (fmi2Component c), (c)) \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v)) \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v)) \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v)) \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v)) \
    X(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v)) \
    X(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), \
      (c, vr, n, v)) \
    X(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), \
      (c, vr, n, v)) \
    X(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), \
      (c, vr, n, v)) \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s)) \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size)) \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size), (c, s, b, size)) \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s), (c, b, size, s)) \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, \
                                     const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]), \
      (c, u, nu, k, nk, dk, du)) \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, \
                                    const fmi2Integer order[], const fmi2Real v[]), (c, vr, n, order, v)) \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, \
                                     const fmi2Integer order[], fmi2Real v[]), (c, vr, n, order, v)) \
    X(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior), (c, t, h, no_prior)) \
    X(fmi2CancelStep, (fmi2Component c), (c)) \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (c, s, v)) \
    X(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v), (c, s, v)) \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v), (c, s, v)) \
    X(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v), (c, s, v)) \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v), (c, s, v))

/* The layer's functions, looked up when it is loaded. */
typedef struct {
    void *library;
    fmi2InstantiateTYPE *fmi2Instantiate;
    fmi2FreeInstanceTYPE *fmi2FreeInstance;
#define FIELD(name, parameters, arguments) name##TYPE *name;
    INSTANCE_FUNCTIONS(FIELD)
#undef FIELD
} Layer;

static Layer layer;
static size_t live_instances;          /* instances created through this entry and not yet freed */
static pthread_mutex_t entry_lock = PTHREAD_MUTEX_INITIALIZER;
static char own_dir[PATH_MAX];         /* absolute folder of this library (binaries/linux64) */

/* Where this library lies, taken at load time: the host may pass a relative path to dlopen and
 * change its working directory before it instantiates. */
__attribute__((constructor)) static void find_own_dir(void) {
    Dl_info info;
    char resolved[PATH_MAX];
    if (!dladdr((void *)&find_own_dir, &info) || !info.dli_fname || !realpath(info.dli_fname, resolved)) return;
    char *slash = strrchr(resolved, '/');
    if (slash) *slash = '\0';
    snprintf(own_dir, sizeof own_dir, "%s", resolved);
}

static void report(const fmi2CallbackFunctions *functions, const char *instance, const char *message) {
    if (!functions || !functions->logger) return;
    char escaped[2 * MESSAGE_SIZE];
    antislip_escape_percent(message, escaped, sizeof escaped);
    functions->logger(functions->componentEnvironment, instance ? instance : "?", fmi2Error, "logStatusError",
                      escaped);
}

/* Make sure an interpreter runs: the host's, or the bundled one started through runtime.so under the
 * process-wide lock. Returns 0, or -1 with a message. */
static int ensure_interpreter(char *error, size_t size) {
    int (*running)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running && running()) return 0; /* a Python host: share its interpreter */
    char path[PATH_MAX + 64], runtime_dir[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/" ANTISLIP_LAYER_DIR "/runtime.so", own_dir);
    snprintf(runtime_dir, sizeof runtime_dir, "%s/" ANTISLIP_LAYER_DIR "/" ANTISLIP_RUNTIME_DIR, own_dir);
    if (antislip_elf_complete(path, error, size) != 0) return -1;
    /* RTLD_GLOBAL: the first runtime.so loaded in the process provides the lock every FMU takes. */
    void *runtime = dlopen(path, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
    if (!runtime) {
        snprintf(error, size, "cannot load the FMU's runtime starter: %s", dlerror());
        return -1;
    }
    pthread_mutex_t *lock = (pthread_mutex_t *)dlsym(RTLD_DEFAULT, ANTISLIP_RUNTIME_LOCK);
    antislip_runtime_start_fn *start = (antislip_runtime_start_fn *)dlsym(runtime, ANTISLIP_RUNTIME_START);
    if (!lock || !start) {
        snprintf(error, size, "%.3000s lacks its entry points", path);
        return -1;
    }
    pthread_mutex_lock(lock);
    int started = start(runtime_dir, error, size);
    pthread_mutex_unlock(lock);
    return started < 0 ? -1 : 0;
}

/* Load the layer and look up its functions (entry_lock held, no layer loaded). */
static int load_layer(char *error, size_t size) {
    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/" ANTISLIP_LAYER_DIR "/layer.so", own_dir);
    Layer loaded = {0};
    if (antislip_elf_complete(path, error, size) != 0) return -1;
    if (!(loaded.library = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        snprintf(error, size, "cannot load the FMU's layer: %s", dlerror());
        return -1;
    }
    int missing = 0;
#define LOOK_UP(name, parameters, arguments) \
    missing |= !(loaded.name = (name##TYPE *)dlsym(loaded.library, #name));
    LOOK_UP(fmi2Instantiate, , ) LOOK_UP(fmi2FreeInstance, , )
    INSTANCE_FUNCTIONS(LOOK_UP)
#undef LOOK_UP
    if (missing) {
        snprintf(error, size, "%.3000s lacks an FMI function", path);
        dlclose(loaded.library);
        return -1;
    }
    layer = loaded;
    return 0;
}

/* One instance fewer; the layer is unloaded with the last one. */
static void release_layer(void) {
    pthread_mutex_lock(&entry_lock);
    if (live_instances > 0 && --live_instances == 0 && layer.library) {
        dlclose(layer.library);
        memset(&layer, 0, sizeof layer);
    }
    pthread_mutex_unlock(&entry_lock);
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

/* The layer is loaded and counted under entry_lock, but called outside it: a layer call takes
 * Python's GIL, and a host that holds the GIL while it calls an FMU must never wait here for a
 * thread that waits for the GIL. */
FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                          const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                          fmi2Boolean logging_on) {
    char error[MESSAGE_SIZE], message[MESSAGE_SIZE + 64];
    pthread_mutex_lock(&entry_lock);
    if (!layer.library) {
        if (!*own_dir) snprintf(error, sizeof error, "cannot find the folder of the FMU's library");
        if (!*own_dir || ensure_interpreter(error, sizeof error) != 0 || load_layer(error, sizeof error) != 0) {
            pthread_mutex_unlock(&entry_lock);
            snprintf(message, sizeof message, "fmi2Instantiate: %s", error);
            report(functions, name, message);
            return NULL;
        }
    }
    live_instances++; /* counted before the call, so no other thread unloads the layer during it */
    fmi2InstantiateTYPE *instantiate = layer.fmi2Instantiate;
    pthread_mutex_unlock(&entry_lock);
    fmi2Component instance = instantiate(name, type, guid, resources, functions, visible, logging_on);
    if (!instance) release_layer();
    return instance;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    if (!c || !layer.fmi2FreeInstance) return;
    layer.fmi2FreeInstance(c);
    release_layer();
}

/* Every other call goes to the layer as it is; without a layer no instance exists, so it is an error. */
#define FORWARD(name, parameters, arguments) \
    FMI2_Export fmi2Status name parameters { return layer.name ? layer.name arguments : fmi2Error; }
INSTANCE_FUNCTIONS(FORWARD)
#undef FORWARD
