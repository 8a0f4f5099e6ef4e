"""The materials of Table I of Hogg ("Two-dimensional granular slumps down slopes"): grain
size, bulk density, internal and bed friction angles with their uncertainties. Importable
from `slumpwarp.core.parameters` too (and `slumpwarp.MATERIALS`, `slumpwarp.Material`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Material:
    """One row of Table I. Angles in degrees; "x ± e" is stored as (x, e)."""

    key: str
    name: str
    diameter_um: float
    bulk_density_g_cm3: float
    phi_deg: float
    phi_uncertainty_deg: float
    delta_deg: float
    delta_uncertainty_deg: float


MATERIALS: dict[str, Material] = {
    m.key: m
    for m in (
        Material("ballotini-100", "Ballotini 100 um", 100, 2.5, 25.5, 0.5, 21.0, 0.5),
        Material("ballotini-350", "Ballotini 350 um", 350, 2.5, 22.5, 0.5, 19.0, 0.5),
        Material("pvc-140", "PVC powder 140 um", 140, 0.57, 19.5, 0.5, 25.0, 0.5),
        Material("mustard-1500", "Mustard seeds 1500 um", 1500, 1.3, 26.0, 1.0, 21.0, 1.0),
    )
}


def get_material(key: str) -> Material:
    try:
        return MATERIALS[key]
    except KeyError:
        from .parameters import ParameterError  # parameters imports this module
        raise ParameterError(
            f"material = {key!r} is unknown; allowed: {', '.join(MATERIALS)}") from None
