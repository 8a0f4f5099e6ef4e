"""The data contract (docs/data.md) in one table: the quantities a store, the API dataset,
``slumpwarp solve --json``, ``slumpwarp summarize`` and the figures name, their units, their SI
variants and the two kinds of store. Everything here is plain data and two functions (the
quantities' unit attrs, and the JSON form of what stores and sidecars hold), so every
layer may import it (it lives in the core, which imports nothing above itself).

Units: every ``units`` attribute parses in pint and CF (udunits). A quantity in the paper's
units has ``units = "1"``, ``scale`` (the per-member variable in SI whose product with it gives
SI), ``si_units`` and ``dimensionless_units`` (the paper's spelling), made by `unit_attrs`.
"""

from __future__ import annotations

import math

import numpy as np

# --------------------------------------------------------------------------- store kinds

#: root attr ``schema`` of an ensemble store (``slumpwarp run``)
ENSEMBLE_SCHEMA = "slumpwarp-ensemble"
#: root attr ``kind`` of a posterior store (``slumpwarp calibrate``)
POSTERIOR_KIND = "slumpwarp-posterior"
#: the two kinds of store: name -> (root attr, its value)
STORE_KINDS = {"ensemble": ("schema", ENSEMBLE_SCHEMA), "posterior": ("kind", POSTERIOR_KIND)}

# --------------------------------------------------------------------------- units

#: the paper's time and velocity units (lengths in x0, depths in h0)
TIME_UNITS = "x0/sqrt(K g cos(theta) h0)"
VELOCITY_UNITS = "sqrt(K g cos(theta) h0)"
#: quantity kind -> its unit in the paper's spelling
PAPER_UNIT_OF_KIND = {"length": "x0", "depth": "h0", "time": TIME_UNITS, "velocity": VELOCITY_UNITS}
#: quantity kind -> the per-member scale variable (SI) that turns it into SI
SCALE_OF_KIND = {"depth": "lock_height", "length": "lock_length", "time": "time_scale",
                 "velocity": "velocity_scale"}
SCALES = {  # scale variable: (SI units, meaning)
    "lock_height": ("m", "h0, depth scale"),
    "lock_length": ("m", "x0, length scale"),
    "time_scale": ("s", "x0 / sqrt(K g cos(theta) h0), time scale"),
    "velocity_scale": ("m/s", "sqrt(K g cos(theta) h0), velocity scale"),
}
#: the paper's spellings (today's and those of stores written before the contract) -> scale
PAPER_UNITS = {"h0": "lock_height", "x0": "lock_length", TIME_UNITS: "time_scale",
               "x0 / (K g cos(theta) h0)^(1/2)": "time_scale",
               VELOCITY_UNITS: "velocity_scale", "(K g cos(theta) h0)^(1/2)": "velocity_scale"}
CF_UNITS = {"m2": "m^2"}  # older spellings that pint does not parse


def unit_attrs(units: str) -> dict:
    """The attrs of a variable whose units were ``units`` in the paper's spelling ("h0", "x0",
    TIME_UNITS, ...) or in SI: CF/pint-parseable ``units`` and, for the paper's units, the scale."""
    if units in PAPER_UNITS:
        scale = PAPER_UNITS[units]
        return {"units": "1", "scale": scale, "si_units": SCALES[scale][0], "dimensionless_units": units}
    return {"units": CF_UNITS.get(units, units)}


# --------------------------------------------------------------------------- quantities

# name: (dtype, units, long name). All (member,), chunked by batch.
INPUTS = {
    "case_index": ("int32", "1", "index of the member's case along dimension case"),
    "slope_deg": ("float64", "degree", "slope angle theta"),
    "lock_length": ("float64", "m", "lock length x0"),
    "lock_height": ("float64", "m", "lock height h0"),
    "area": ("float64", "m2", "lock area per unit width x0 h0"),
    "aspect_ratio": ("float64", "1", "lock aspect ratio a = h0/x0"),
    "chute_length": ("float64", "m", "chute length from the back wall"),
    "delta_deg": ("float64", "degree", "bed friction angle delta"),
    "phi_deg": ("float64", "degree", "internal friction angle phi"),
    "K": ("float64", "1", "Earth-pressure coefficient (eq. 2.11, delta capped at phi, or fixed)"),
    "eps": ("float64", "1", "friction number eps, real cube root of eq. 2.10 (< 0 where delta < theta)"),
}

# name: (dtype, fill value, units, long name). All (member,), chunked by batch; dimensionless units
# of the paper: lengths / x0, depths / h0, times / (x0 / sqrt(K g cos(theta) h0)).
RESULTS = {
    "eps3": ("float64", np.nan, "1", "eps^3 as used by the solver (friction_term - gravity_term)"),
    "h_inf": ("float64", np.nan, "h0", "deposit depth at the back wall x = 0"),
    "runout": ("float64", np.nan, "x0", "far edge of the last cell deeper than runout_threshold"),
    "runout_mass99": ("float64", np.nan, "x0", "position holding 99% of the mass in the chute"),
    "t_wall_arrest": ("float64", np.nan, TIME_UNITS,
                      "time the back-wall cell last came to rest (NaN: it never moved)"),
    "t_stop": ("float64", np.nan, TIME_UNITS, "time the whole layer came to rest (NaN: it did not)"),
    "t_bulk_stop": ("float64", np.nan, TIME_UNITS,
                    "end of the last step in which some cell's discharge |q| exceeded stop_discharge "
                    "(grid-converged stop time; NaN where t_stop is)"),
    "mass_error": ("float64", np.nan, "1", "(mass in chute + mass out - supplied) / supplied (supplied: initial + inflow)"),
    "mass_left": ("float64", np.nan, "1", "fraction of the supplied mass that passed the open ends"),
    "steps": ("int64", -1, "1", "time steps taken (-1: not run)"),
    "status": ("int8", -1, "1", "solver status (-1: not run)"),
    "reason": ("int8", -1, "1", "why the member stopped (-1: not run)"),
    # refailure detection and the front's first arrest (SolveResult.REFAILURE_FIELDS)
    "refailure_count": ("int32", -1, "1", "times a deposited region started moving again after the "
                        "front's first arrest (-1: not run)"),
    "surge_count": ("int32", -1, "1", "times a deposited region started moving again before the "
                    "front's first arrest, during the primary slump (-1: not run)"),
    "t_refailure": ("float64", np.nan, TIME_UNITS, "start of the first refailure (NaN: none)"),
    "x_refailure": ("float64", np.nan, "x0", "centre of the first remobilised cell (NaN: no refailure)"),
    "refailure_x_min": ("float64", np.nan, "x0", "upslope edge reached by the first refailure's region"),
    "refailure_x_max": ("float64", np.nan, "x0", "downslope edge reached by the first refailure's region"),
    "t_refailure_end": ("float64", np.nan, TIME_UNITS, "time the first refailure's region came to rest"),
    "runout_first_arrest": ("float64", np.nan, "x0", "threshold runout when the front first came to rest"),
    "t_first_arrest": ("float64", np.nan, TIME_UNITS, "time the front first came to rest"),
    "runout_extension": ("float64", np.nan, "x0", "final runout minus runout_first_arrest"),
    "deposit_peak_x": ("float64", np.nan, "x0", "position of the deposit's highest interior maximum (NaN: none)"),
    "deposit_peak_rise": ("float64", np.nan, "h0", "rise of that maximum above the deposit upslope of it"),
}

# name: (units, long name); (member, time, x) in the run precision, chunks (batch_size, 1, n_x)
SNAPSHOT_PROFILES = {"snapshot_h": ("h0", "depth h/h0 at the snapshot times"),
                     "snapshot_u": (VELOCITY_UNITS, "depth-averaged velocity u at the snapshot times")}
# name: (units, long name); (member, time) float64, chunks (batch_size, n_time)
SNAPSHOT_POSITIONS = {"snapshot_front": ("x0", "front: far edge of the last cell deeper than runout_threshold"),
                      "snapshot_tip": ("x0", "tip: far edge of the wetted region (h > h_dry)")}

#: per-member results of a solve (`SolveResult`, the API, ``solve --json``) and their kind
#: (None: a pure number)
RESULT_KINDS = {"h_inf": "depth", "runout": "length", "runout_mass99": "length", "t_wall_arrest": "time",
                "t_stop": "time", "t_bulk_stop": "time", "mass_error": None, "mass_left": None}

#: a quantity's name in SI (suffix ``_m``, ``_s``): in the store, the API dataset and ``solve
#: --json`` the plain names are in the paper's units; the SI variants carry these names
#: (``summarize`` reports ``h_inf``, ``runout``, ``t_stop``, ``t_bulk_stop``, ``runout_extension`` in SI
#: under them)
SI_NAMES = {"h_inf": "h_inf_m", "runout": "runout_m", "runout_mass99": "runout_mass99_m",
            "t_wall_arrest": "t_wall_arrest_s", "t_stop": "t_stop_s", "t_bulk_stop": "t_bulk_stop_s",
            "runout_extension": "runout_extension_m"}
#: the solve results with an SI variant: name -> (SI name, kind)
SOLVE_SI_FIELDS = {name: (SI_NAMES[name], kind) for name, kind in RESULT_KINDS.items() if kind}
#: ``summarize`` reports these in SI, under their SI names
SUMMARY_SI_NAMES = {name: SI_NAMES[name] for name in ("h_inf", "runout", "t_stop", "t_bulk_stop",
                                                      "runout_extension")}


def json_float(value) -> float | None:
    """``value`` as a float, or None where it is not finite (NaN: not measured), which JSON
    writes as null (NaN and Infinity are not JSON): the one JSON-safe float of the package."""
    value = float(value)
    return value if math.isfinite(value) else None


def json_safe(value):
    """``value`` as plain JSON data: dicts (str keys), lists (from lists, tuples and arrays),
    bool, int and float from their NumPy kinds, and every non-finite float (NaN: not measured)
    as None, which JSON writes as null (NaN and Infinity are not JSON, nor zarr attrs)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return json_float(value)
    return value
