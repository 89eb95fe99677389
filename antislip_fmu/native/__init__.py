"""The FMUs' own FMI 2.0 Co-Simulation binary layer.

* ``fmi2_layer.c``: the FMI functions; maps each call onto the model's ``Fmi2Slave`` methods,
  keeps the FMI state machine, checks value references, reports errors through the logger.
* ``interpreter.c``: starts the Python interpreter the FMU was built for when the host runs none.
* ``fmu_entry.py``: the ``__init__.py`` of each FMU's private package, called by the layer.
* :mod:`.compiler`: compiles the layer for one FMU at build time.
"""
