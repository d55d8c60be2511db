"""The native FMU (RotorBladeNative): FMI entry points over the compiled kernel (rotorblade_native.c)
and the model data baked into it at build time (bake.py).  Built by build_fmu.py --native."""
