/* runtime.c: start the Python runtime an FMU carries, in a process that runs no Python.
 *
 * The FMU carries an interpreter in binaries/linux64/<model>/pythonX.Y/: its shared library
 * (stripped), its standard library's needed part as a zip of bytecode, and a few extension
 * modules (lib-dynload/). This file is compiled against that interpreter's own headers, whose struct
 * layouts (PyPreConfig, PyConfig) it uses, but links no libpython: it loads the bundled library
 * into the global scope (the extension modules resolve Python's symbols there) and calls it through
 * pointers looked up in it. The interpreter starts isolated from whatever Python the machine has:
 * no environment variable, user site, site-packages or working directory is read, the search path
 * is exactly the zip and lib-dynload, UTF-8 mode (so no locale decides an encoding), no signal
 * handlers (the host keeps its own), no bytecode written.
 *
 * One interpreter per process: every FMU of this project carries a copy of this library, loaded
 * into the global scope, and every copy takes the lock of the first one loaded (fmi2_entry.c looks
 * it up with dlsym(RTLD_DEFAULT)), so FMUs instantiated at the same moment from two threads start
 * one interpreter, and an FMU that comes second uses the one already running.
 *
 * The interpreter is never finalised: finalising at fmi2FreeInstance would break the other FMUs
 * sharing it (CPython cannot be started again reliably), and finalising at unload would run inside
 * the C runtime's exit sequence. Loaded with RTLD_NODELETE, it is reclaimed with the process.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "elf_check.h"
#include "layer.h"

#define EXPORT __attribute__((visibility("default")))

/* The process-wide start lock (the first loaded copy's is the one every copy takes). */
EXPORT pthread_mutex_t antislip_runtime_lock = PTHREAD_MUTEX_INITIALIZER;

/* The C API functions used here, looked up in the bundled libpython. */
typedef struct {
    __typeof__(&Py_IsInitialized) is_initialized;
    __typeof__(&Py_GetVersion) get_version;
    __typeof__(&PyPreConfig_InitIsolatedConfig) preconfig_isolated;
    __typeof__(&Py_PreInitialize) pre_initialize;
    __typeof__(&PyConfig_InitIsolatedConfig) config_isolated;
    __typeof__(&PyConfig_SetBytesString) set_bytes_string;
    __typeof__(&PyWideStringList_Append) list_append;
    __typeof__(&Py_DecodeLocale) decode_locale;
    __typeof__(&PyMem_RawFree) raw_free;
    __typeof__(&Py_InitializeFromConfig) initialize;
    __typeof__(&PyConfig_Clear) config_clear;
    __typeof__(&PyStatus_Exception) is_exception;
    __typeof__(&PyEval_SaveThread) save_thread;
} Api;

static int fail(char *error, size_t size, const char *format, const char *a, const char *b) {
    snprintf(error, size, format, a, b);
    return -1;
}

static int look_up(void *library, Api *api) {
#define LOOK_UP(field, name) if (!(api->field = (__typeof__(api->field))dlsym(library, #name))) return -1;
    LOOK_UP(is_initialized, Py_IsInitialized) LOOK_UP(get_version, Py_GetVersion)
    LOOK_UP(preconfig_isolated, PyPreConfig_InitIsolatedConfig) LOOK_UP(pre_initialize, Py_PreInitialize)
    LOOK_UP(config_isolated, PyConfig_InitIsolatedConfig) LOOK_UP(set_bytes_string, PyConfig_SetBytesString)
    LOOK_UP(list_append, PyWideStringList_Append) LOOK_UP(decode_locale, Py_DecodeLocale)
    LOOK_UP(raw_free, PyMem_RawFree) LOOK_UP(initialize, Py_InitializeFromConfig)
    LOOK_UP(config_clear, PyConfig_Clear) LOOK_UP(is_exception, PyStatus_Exception)
    LOOK_UP(save_thread, PyEval_SaveThread)
#undef LOOK_UP
    return 0;
}

/* Append a file-system path to a PyWideStringList (after pre-initialisation: UTF-8 decoding).
 * Returns 0, or -1 when the path cannot be decoded or stored. */
static int append_path(const Api *api, PyWideStringList *list, const char *path) {
    wchar_t *wide = api->decode_locale(path, NULL);
    if (!wide) return -1;
    PyStatus status = api->list_append(list, wide);
    api->raw_free(wide);
    return api->is_exception(status) ? -1 : 0;
}

/* Configure and start the interpreter of the loaded library. */
static int initialize(const Api *api, const char *runtime_dir, const char *zip, const char *dynload,
                      char *error, size_t size) {
    PyPreConfig preconfig;
    api->preconfig_isolated(&preconfig);
    preconfig.utf8_mode = 1;
    PyStatus status = api->pre_initialize(&preconfig);
    if (api->is_exception(status))
        return fail(error, size, "cannot pre-initialise the FMU's Python runtime: %s%s",
                    status.err_msg ? status.err_msg : "unknown error", "");

    PyConfig config;
    api->config_isolated(&config);
    config.install_signal_handlers = 0;
    config.site_import = 0;
    config.write_bytecode = 0;
    config.pathconfig_warnings = 0;
    config.module_search_paths_set = 1;
#if PY_VERSION_HEX >= 0x030B0000
    config.safe_path = 1;
#endif
    status = api->set_bytes_string(&config, &config.home, runtime_dir);
    if (!api->is_exception(status)) status = api->set_bytes_string(&config, &config.program_name, "antislip-fmu");
    if (!api->is_exception(status)) {
        if (append_path(api, &config.module_search_paths, zip) != 0 ||
            append_path(api, &config.module_search_paths, dynload) != 0) {
            api->config_clear(&config);
            return fail(error, size, "cannot set the search path of the FMU's Python runtime in %s%s", runtime_dir, "");
        }
        status = api->initialize(&config);
    }
    api->config_clear(&config);
    if (api->is_exception(status))
        return fail(error, size, "cannot start the FMU's Python runtime in %s: %s", runtime_dir,
                    status.err_msg ? status.err_msg : "unknown error");
    api->save_thread(); /* release the GIL: every FMI call takes it with PyGILState_Ensure */
    return 1;
}

EXPORT int antislip_runtime_start(const char *runtime_dir, char *error, size_t size) {
    /* An interpreter in the global scope: the host's, or one an FMU started before. */
    __typeof__(&Py_IsInitialized) running = (__typeof__(running))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running) {
        if (running()) return 0;
        __typeof__(&Py_GetVersion) version = (__typeof__(version))dlsym(RTLD_DEFAULT, "Py_GetVersion");
        return fail(error, size, "this process has a Python library loaded (version %.20s) but no interpreter "
                    "running, so the FMU cannot start its own Python %s runtime beside it",
                    version ? version() : "unknown", ANTISLIP_PYTHON_VERSION);
    }

    char library_path[4096], zip[4096], dynload[4096];
    struct stat info;
    snprintf(library_path, sizeof library_path, "%s/" ANTISLIP_LIBPYTHON, runtime_dir);
    snprintf(zip, sizeof zip, "%s/" ANTISLIP_STDLIB_ZIP, runtime_dir);
    snprintf(dynload, sizeof dynload, "%s/lib-dynload", runtime_dir);
    if (stat(library_path, &info) != 0 || stat(zip, &info) != 0 || stat(dynload, &info) != 0)
        return fail(error, size, "the FMU's Python runtime is incomplete: %s must hold " ANTISLIP_LIBPYTHON ", "
                    ANTISLIP_STDLIB_ZIP " and lib-dynload/%s", runtime_dir, "");

    char why[4096];
    if (antislip_elf_complete(library_path, why, sizeof why) != 0)
        return fail(error, size, "cannot load the FMU's Python runtime: %s%s", why, "");
    /* RTLD_GLOBAL: the standard library's extension modules find Python's symbols in the global
     * scope. RTLD_NODELETE: the running interpreter stays mapped when the host unloads the FMU. */
    void *library = dlopen(library_path, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
    if (!library)
        return fail(error, size, "cannot load the FMU's Python runtime (Linux x86-64 with a glibc at least as new "
                    "as the build machine's is needed): %s%s", dlerror(), "");
    Api api;
    if (look_up(library, &api) != 0)
        return fail(error, size, "%s lacks a function of the Python C API: %s", library_path, dlerror());
    const char *version = api.get_version();
    size_t n = strlen(ANTISLIP_PYTHON_VERSION);
    if (strncmp(version, ANTISLIP_PYTHON_VERSION, n) != 0 || version[n] != '.')
        return fail(error, size, "%s is Python %.20s, not the " ANTISLIP_PYTHON_VERSION " this FMU was built for",
                    library_path, version);
    return initialize(&api, runtime_dir, zip, dynload, error, size);
}
