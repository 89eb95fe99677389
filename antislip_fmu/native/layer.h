/* layer.h: what the two translation units of the FMU's native layer share.
 *
 * The build (antislip_fmu/native/compiler.py) defines, per FMU and build:
 *   ANTISLIP_MODEL_IDENTIFIER  model identifier = the Fmi2Slave class name, e.g. "AntiSlipPlant"
 *   ANTISLIP_MODULE            the adapter module inside the private package, e.g. "AntiSlipPlant"
 *   ANTISLIP_PACKAGE           the FMU's private package, e.g. "_antislip_AntiSlipPlant_1a2b3c4d5e6f"
 *   ANTISLIP_GUID              the GUID of the model description
 *   ANTISLIP_PYTHON_HOME       home (prefix) of the interpreter the FMU was built for
 *   ANTISLIP_PYTHON_VERSION    its "major.minor", e.g. "3.11"
 *   ANTISLIP_LIBPYTHON         soname of its libpython, e.g. "libpython3.11.so.1.0"
 */
#ifndef ANTISLIP_LAYER_H
#define ANTISLIP_LAYER_H

#include <stddef.h>

/* Environment variable that overrides ANTISLIP_PYTHON_HOME. */
#define ANTISLIP_HOME_VARIABLE "ANTISLIP_PYTHONHOME"

/* Make sure an interpreter runs in this process, and that this thread may take its GIL.
 * Shares the host's interpreter when one runs; otherwise starts the one the FMU was built for
 * (once per process; it is never finalised: see interpreter.c).
 * Returns 0 on success; otherwise -1 with a message in error[0..size). Thread-safe. */
int antislip_ensure_python(char *error, size_t size);

#endif
