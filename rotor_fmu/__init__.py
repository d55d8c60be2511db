"""rotor-fmu: hub + hinged elastic blades (Liu Yi, Dynamic Analysis of Rotor Blade System).

Physics and solvers in plain Python (no FMI import); the FMU adapter lives in
:mod:`rotor_fmu.fmu`.
"""
from .parameters import ParameterError, RotorParameters

__all__ = ["RotorParameters", "ParameterError"]
__version__ = "0.1.0"
