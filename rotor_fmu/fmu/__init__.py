"""FMI 2.0 co-simulation packaging of the rotor model (pythonfmu adapter + build helpers).

The model itself (``rotor_fmu.simulation``) never imports anything from here.
``rotorblade_slave`` holds the :class:`~rotor_fmu.fmu.rotorblade_slave.RotorBlade`
slave and the variable table; ``rotorblade_shim.c`` is the FMU's native library
(see ``docs/fmu.md``).  Build with ``python build_fmu.py``.
"""
