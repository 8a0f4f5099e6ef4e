"""Ensembles: from an ``ensembles/*.toml`` file to a zarr store of every member's result.

Owns the spec (``spec``: file parsing and validation; ``closure_spec``, ``bed_spec``,
``variant_spec``: the closure, bed and variant tables; ``distributions``), the seeded
sampling (``columns``, ``sampling``), the runner that solves batches on dask workers
(``runner``), the zarr store (``storage``), its lock (``store_lock``) and the check that
a store reproduces its inputs (``verify``).

May import ``slumpwarp.core`` and ``slumpwarp.theory``; never ``analysis`` or ``cli``.

The names below are re-exported so that ``from slumpwarp.ensemble import parse_spec``
and the like keep working.
"""

from .bed_spec import BED_INPUTS, BED_KEYS, BedSpec
from .closure_spec import CLOSURE_INPUTS, ClosureInput
from .columns import COLUMNS, N_UNIFORMS
from .sampling import (Samples, SolveInputs, friction_warnings, member_uniforms, sample_members,
                       solve_group_keys, solve_inputs)
from .spec import (AUTO_BATCH, CASE_KEYS, NUMERICS_KEYS, OUTPUT_KEYS, SNAPSHOT_KEYS, TOP_KEYS, CaseSpec,
                   EnsembleSpec, NumericsSpec, SnapshotSpec, load_spec, parse_spec)
from .variant_spec import DEFAULT_VARIANT, VARIANT_KEYS, VariantSpec

__all__ = ["AUTO_BATCH", "BED_INPUTS", "BED_KEYS", "CASE_KEYS", "CLOSURE_INPUTS", "COLUMNS", "DEFAULT_VARIANT",
           "NUMERICS_KEYS", "N_UNIFORMS", "OUTPUT_KEYS", "SNAPSHOT_KEYS", "TOP_KEYS", "VARIANT_KEYS", "BedSpec",
           "CaseSpec", "ClosureInput", "EnsembleSpec", "NumericsSpec", "Samples", "SnapshotSpec", "SolveInputs",
           "VariantSpec", "friction_warnings", "load_spec", "member_uniforms", "parse_spec", "sample_members",
           "solve_group_keys", "solve_inputs"]
