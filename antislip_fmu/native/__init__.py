"""The FMUs' own FMI 2.0 Co-Simulation binary layer, and the Python runtime each FMU carries.

* ``fmi2_entry.c``: the library a host loads (``binaries/linux64/<model>.so``); no Python
  dependency; shares a running interpreter or starts the bundled one, then loads the layer and
  forwards every FMI call to it.
* ``fmi2_layer.c``: the FMI functions; maps each call onto the model's ``Fmi2Slave`` methods,
  keeps the FMI state machine, checks value references, reports errors through the logger.
* ``runtime.c``: starts the interpreter the FMU carries, isolated, once per process.
* ``fmu_entry.py``: the ``__init__.py`` of each FMU's private package, called by the layer.
* :mod:`.compiler`: compiles the three libraries for one FMU at build time.
* :mod:`.runtime`: assembles the runtime an FMU carries (libpython, standard-library zip,
  extension modules, licences).
"""
