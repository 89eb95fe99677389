"""Exceptions of antislip-fmu outside the co-simulation master (see :mod:`antislip_fmu.cosim.errors`)."""


class AntiSlipError(Exception):
    """Base class of the package's own errors."""


class BuildError(AntiSlipError, RuntimeError):
    """An FMU could not be built (the message names the script or tool and the reason)."""
