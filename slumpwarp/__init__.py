"""slumpwarp: ensembles of granular slumps down slopes (Hogg's shallow-layer theory) in Warp."""

from .core.parameters import (MATERIALS, Material, MemberParameters, Numerics, ParameterError,
                         SlumpCase, earth_pressure_coefficient, eps_cubed)
from .core.solver import Reason, SlumpSolver, SolveResult, Status, solve

__version__ = "0.1.0"

__all__ = ["MATERIALS", "Material", "MemberParameters", "Numerics", "ParameterError", "SlumpCase",
           "earth_pressure_coefficient", "eps_cubed", "Reason", "SlumpSolver", "SolveResult",
           "Status", "solve", "__version__"]
