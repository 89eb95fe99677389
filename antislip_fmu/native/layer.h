/* layer.h: what the libraries of an FMU's native layer share.
 *
 * An FMU's binaries/linux64/ holds three libraries of this project (docs/native.md):
 *   <model>.so               fmi2_entry.c: what the host loads; no Python dependency; chooses the
 *                            runtime, loads the layer and hands every FMI call to it
 *   <model>/layer.so         fmi2_layer.c: the FMI functions over the model's Python object, on the
 *                            stable ABI of Python 3.10, bound to whichever interpreter runs
 *   <model>/runtime.so       runtime.c: starts the interpreter the FMU carries, in <model>/pythonX.Y/
 *
 * The build (antislip_fmu/native/compiler.py) defines, per FMU and build:
 *   ANTISLIP_MODEL_IDENTIFIER  model identifier = the Fmi2Slave class name, e.g. "AntiSlipPlant"
 *   ANTISLIP_MODULE            the adapter module inside the private package, e.g. "AntiSlipPlant"
 *   ANTISLIP_PACKAGE           the FMU's private package, e.g. "_antislip_AntiSlipPlant_1a2b3c4d5e6f"
 *   ANTISLIP_GUID              the GUID of the model description
 *   ANTISLIP_PYTHON_VERSION    "major.minor" of the bundled interpreter, e.g. "3.11"
 *   ANTISLIP_LIBPYTHON         file name of its shared library, e.g. "libpython3.11.so.1.0"
 *   ANTISLIP_STDLIB_ZIP        file name of its zipped standard library, e.g. "python311.zip"
 */
#ifndef ANTISLIP_LAYER_H
#define ANTISLIP_LAYER_H

#include <stddef.h>

/* Folder of an FMU's own libraries and runtime, beside <model>.so. */
#define ANTISLIP_LAYER_DIR ANTISLIP_MODEL_IDENTIFIER
/* The runtime's folder inside it. */
#define ANTISLIP_RUNTIME_DIR "python" ANTISLIP_PYTHON_VERSION

/* runtime.so's entry: make sure an interpreter runs in this process, starting the one in
 * runtime_dir (the bundled pythonX.Y folder) when none does. The caller holds the process-wide lock
 * antislip_runtime_lock (of the first runtime.so loaded, found with dlsym(RTLD_DEFAULT)).
 * Returns 0 when an interpreter runs, 1 when this call started the bundled one, -1 with a message in
 * error[0..size) when none can run. */
typedef int antislip_runtime_start_fn(const char *runtime_dir, char *error, size_t size);
#define ANTISLIP_RUNTIME_START "antislip_runtime_start"
#define ANTISLIP_RUNTIME_LOCK "antislip_runtime_lock"

#endif
