"""Base class of the PythonFMU test FMUs: variables declared in one call per causality.

Bundled into each test FMU as a project file (``tests/testfmus.py``).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability


class CosimSlave(Fmi2Slave):
    """An ``Fmi2Slave`` with :meth:`declare`."""

    def declare(self, kind, causality, variability=None, **variables):
        """Register one variable of type ``kind`` per keyword, in the given order.

        A keyword's value is the variable's start value (kept as the attribute of that name), or a
        function computing it (its getter, for outputs computed from other attributes).
        """
        for name, value in variables.items():
            options = {"causality": Fmi2Causality[causality]}
            if variability is not None:
                options["variability"] = Fmi2Variability[variability]
            if callable(value):
                options["getter"] = value
            else:
                setattr(self, name, value)
            self.register_variable(kind(name, **options))
