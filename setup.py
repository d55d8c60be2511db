"""Build of the compiled kernel (rotor_fmu/_kernel/rotor_kernel.c).

The kernel is a plain C library (no Python C API), loaded by rotor_fmu/kernel.py through
ctypes.  It is built as an optional extension: without a C compiler the install still
succeeds and rotor_fmu runs its numpy backend (and says so once in the log).
"""
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class plain_c_build_ext(build_ext):
    """The library exports the rk_* functions, not a Python module's PyInit_ entry point."""

    def get_export_symbols(self, ext):
        return []


# -Wno-psabi: the kernel's 4-double vectors (GCC vector extension) have no AVX registers in the
# baseline clone; they never cross a function boundary (always_inline helpers), so no ABI is involved.
# -fno-wrapv: Python's own CFLAGS (sysconfig) carry -fwrapv, under which GCC may not assume that the
# kernel's int index arithmetic never wraps, and vectorises its factorisations less well (the FE blade's
# 62x62 Cholesky: the paper scene 1.13x faster without it, the modal one 1.02x; same results)
setup(
    ext_modules=[Extension("rotor_fmu._rotor_kernel", sources=["rotor_fmu/_kernel/rotor_kernel.c"],
                           depends=["rotor_fmu/_kernel/rotor_kernel.h"],
                           extra_compile_args=["-O3", "-std=c99", "-fno-math-errno", "-fopenmp-simd", "-Wno-psabi", "-fno-wrapv"],
                           libraries=["m"], optional=True)],
    cmdclass={"build_ext": plain_c_build_ext},
)
