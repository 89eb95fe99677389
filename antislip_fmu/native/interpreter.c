/* interpreter.c: start the Python interpreter the FMU was built for, if the host runs none.
 *
 * Compiled against the full C API of the build interpreter, not the stable ABI: the code below runs
 * only when no interpreter is initialised in this process, and then it first checks that the
 * libpython it talks to is the build's version, so the PyConfig layout it uses is the right one.
 * Everything the layer does once an interpreter runs lives in fmi2_layer.c, on the stable ABI.
 *
 * An interpreter started here is never finalised. Finalising at fmi2FreeInstance would break other
 * FMUs of the process that share it (CPython cannot be re-initialised reliably), and finalising
 * at library unload runs inside the C runtime's exit sequence, where another library may already
 * be gone. Pinned (RTLD_NODELETE) and left running, it is simply reclaimed with the process.
 */
#include <Python.h>

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "layer.h"

static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;

static int fail(char *error, size_t size, const char *text, const char *detail) {
    snprintf(error, size, "%s%s", text, detail ? detail : "");
    return -1;
}

/* Start the build's interpreter; the caller holds start_lock and no interpreter runs. */
static int start_interpreter(char *error, size_t size) {
    /* The libpython we link against must be the one that answers: a C host may have linked another
     * version, and then this file's PyConfig would be read with the wrong layout. */
    const char *version = Py_GetVersion();
    size_t n = strlen(ANTISLIP_PYTHON_VERSION);
    if (strncmp(version, ANTISLIP_PYTHON_VERSION, n) != 0 || version[n] != '.')
        return fail(error, size, "this FMU was built for Python " ANTISLIP_PYTHON_VERSION
                    ", but the process provides a different libpython: ", version);

    /* Make libpython's symbols global: extension modules of the standard library (math, _struct, ...)
     * do not link libpython and resolve its symbols in the global scope. NODELETE keeps the running
     * interpreter mapped when the host unloads this FMU. */
    if (!dlopen(ANTISLIP_LIBPYTHON, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL | RTLD_NODELETE))
        return fail(error, size, "cannot re-open " ANTISLIP_LIBPYTHON " globally: ", dlerror());

    const char *home = getenv(ANTISLIP_HOME_VARIABLE);
    if (!home || !*home) home = ANTISLIP_PYTHON_HOME;
    char probe[4096];
    struct stat info;
    snprintf(probe, sizeof probe, "%s/lib/python" ANTISLIP_PYTHON_VERSION "/os.py", home);
    if (stat(probe, &info) != 0) {
        snprintf(error, size, "the Python " ANTISLIP_PYTHON_VERSION " runtime this FMU needs is missing: no "
                 "standard library at %s (built for home " ANTISLIP_PYTHON_HOME "; set " ANTISLIP_HOME_VARIABLE
                 " to the prefix of a Python " ANTISLIP_PYTHON_VERSION " installation)", probe);
        return -1;
    }

    /* Isolated: the host's PYTHONPATH, PYTHONHOME, user site and working directory do not leak in;
     * no signal handlers, so the host keeps its own. */
    PyConfig config;
    PyConfig_InitIsolatedConfig(&config);
    config.install_signal_handlers = 0;
    PyStatus status = PyConfig_SetBytesString(&config, &config.home, home);
    if (!PyStatus_Exception(status)) status = Py_InitializeFromConfig(&config);
    PyConfig_Clear(&config);
    if (PyStatus_Exception(status))
        return fail(error, size, "cannot start the Python interpreter: ",
                    status.err_msg ? status.err_msg : "unknown error");
    PyEval_SaveThread(); /* release the GIL: every FMI call takes it with PyGILState_Ensure */
    return 0;
}

int antislip_ensure_python(char *error, size_t size) {
    int result = 0;
    pthread_mutex_lock(&start_lock);
    if (!Py_IsInitialized()) result = start_interpreter(error, size);
    pthread_mutex_unlock(&start_lock);
    return result;
}
