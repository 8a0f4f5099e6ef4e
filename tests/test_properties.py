"""Property-based tests (hypothesis): the solver's invariants over valid parameter ranges, and
clean refusal of invalid ensemble files. Example counts are small (the suite runs on 2 cores);
the numbers run are quoted in docs/reliability.md."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slumpwarp.ensemble import parse_spec, sample_members
from slumpwarp.core.parameters import MemberParameters, Numerics, ParameterError
from slumpwarp.core.solver import Status, solve

from ensemble_fixtures import tiny_text

SOLVER = settings(max_examples=20, deadline=None, derandomize=True, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
INPUTS = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
RESULTS = ("h_inf", "runout", "runout_mass99", "t_wall_arrest", "t_stop", "mass_left", "steps",
           "status", "reason", "deposit")

eps_values = st.lists(st.floats(0.5, 3.0), min_size=1, max_size=4)
cells = st.sampled_from([8, 12, 16])


def _arrest_bound(eps: np.ndarray) -> np.ndarray:
    """Twice the exact front arrest time 2/eps^3 plus the back wall's 1.278/eps^2, plus slack."""
    return 2.0 * (2.0 / eps**3 + 1.3 / eps**2) + 5.0


@SOLVER
@given(eps=eps_values, cpl=cells, precision=st.sampled_from(["float64", "float32"]))
def test_depth_stays_non_negative_mass_is_conserved_and_the_layer_arrests_in_time(eps, cpl, precision):
    eps = np.asarray(eps)
    bound = _arrest_bound(eps)
    r = solve(MemberParameters.from_eps(eps), Numerics(cells_per_lock=cpl, precision=precision),
              device="cpu", snapshot_times=np.linspace(0.0, bound.min(), 4))
    assert np.all(r.status == Status.ARRESTED), r.status_names()
    assert np.all(r.t_stop <= bound), (r.t_stop, bound)
    wet = np.isfinite(r.deposit)
    assert np.all(r.deposit[wet] >= 0)
    snap = r.snapshots.h[np.isfinite(r.snapshots.h)]
    assert np.all(snap >= 0)
    tol = 1e-12 if precision == "float64" else 1e-5
    assert np.all(np.abs(r.mass_error) <= tol), r.mass_error


@SOLVER
@given(slope=st.floats(0.0, 25.0), margin=st.floats(0.5, 15.0), x0=st.floats(0.05, 0.2),
       h0=st.floats(0.02, 0.2), K=st.floats(0.5, 2.0), chute=st.floats(3.0, 20.0))
def test_dimensional_members_conserve_mass_counting_what_left_the_chute(slope, margin, x0, h0, K, chute):
    m = MemberParameters.from_dimensional(slope, x0, h0, min(slope + margin, 89.0), chute * x0, K)
    r = solve(m, Numerics(cells_per_lock=8), device="cpu")
    assert r.status[0] in (Status.ARRESTED, Status.LEFT_CHUTE)
    assert abs(r.mass_error[0]) <= 1e-12
    assert 0.0 <= r.mass_left[0] <= 1.0 + 1e-12
    assert np.all(r.deposit[np.isfinite(r.deposit)] >= 0)


@SOLVER
@given(eps=st.floats(0.5, 3.0), companions=st.lists(st.floats(0.3, 3.0), min_size=1, max_size=6),
       position=st.integers(0, 6))
@pytest.mark.slow
def test_a_member_alone_equals_the_member_anywhere_in_a_batch(eps, companions, position):
    numerics = Numerics(cells_per_lock=10)
    position = min(position, len(companions))
    batch = list(companions)
    batch.insert(position, eps)
    alone = solve(MemberParameters.from_eps([eps]), numerics, device="cpu")
    together = solve(MemberParameters.from_eps(batch), numerics, device="cpu")
    for name in RESULTS:
        a = getattr(alone, name)[0]
        b = getattr(together, name)[position]
        if name == "deposit":
            b = b[: a.size]
        np.testing.assert_array_equal(a, b, err_msg=name)
    # mass_error sums over the batch's padded row: round-off only
    assert abs(alone.mass_error[0] - together.mass_error[position]) <= 1e-15


# --------------------------------------------------------------------------- invalid input


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value == math.inf else
                                                "-inf" if value == -math.inf else repr(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"


def dumps(doc: dict) -> str:
    """A small TOML writer for the spec documents below (tables, arrays of tables, inline)."""
    lines = [f"{k} = {_toml(v)}" for k, v in doc.items() if not isinstance(v, dict) and
             not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for table in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml(vv)}" for kk, vv in table.items()]
    return "\n".join(lines) + "\n"


def _valid_doc() -> dict:
    import tomllib
    return tomllib.loads(tiny_text(4, "times = [0.0, 1.0]\nmembers_per_case = 2"))


def _leaves(doc, path=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(doc, list) and doc and isinstance(doc[0], dict):
        for i, v in enumerate(doc):
            yield from _leaves(v, path + (i,))
    else:
        yield path


LEAVES = list(_leaves(_valid_doc()))
BAD_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1, 0, -1e300, 1e300, 0.0, True, "", "x", [],
                     {}, [1.0, math.nan], {"dist": "normal"}, {"dist": "uniform", "low": 1, "high": 0},
                     {"dist": "lognormal", "median": -1.0, "sigma": 0.1}, 2**63 - 1]),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.text(max_size=5))


def _set(doc, path, value):
    for key in path[:-1]:
        doc = doc[key]
    doc[path[-1]] = value


@pytest.mark.slow
@INPUTS
@given(leaf=st.sampled_from(LEAVES), value=BAD_VALUES)
def test_any_corrupted_value_is_accepted_or_refused_in_one_line(leaf, value):
    doc = _valid_doc()
    _set(doc, leaf, value)
    _check_clean(dumps(doc))


@INPUTS
@given(where=st.sampled_from([(), ("numerics",), ("output",), ("output", "snapshots"), ("case", 0),
                              ("defaults",)]),
       key=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
def test_an_unknown_key_anywhere_is_refused_naming_it(where, key):
    doc = _valid_doc()
    table = doc
    for k in where:
        table = table[k]
    if key in table or (where == () and key in ("case", "defaults", "numerics", "output")):
        return
    from slumpwarp.ensemble import CASE_KEYS, NUMERICS_KEYS, OUTPUT_KEYS, SNAPSHOT_KEYS, TOP_KEYS
    allowed = {(): TOP_KEYS, ("numerics",): NUMERICS_KEYS, ("output",): OUTPUT_KEYS,
               ("output", "snapshots"): SNAPSHOT_KEYS, ("case", 0): CASE_KEYS,
               ("defaults",): CASE_KEYS}[where]
    if key in allowed:
        return
    table[key] = 1.0
    with pytest.raises(ParameterError, match=f"unknown key .*'{key}'") as info:
        parse_spec(dumps(doc))
    assert "\n" not in str(info.value)


def _check_clean(text: str) -> None:
    """Either a valid ensemble (it samples) or a one-line ParameterError; nothing else."""
    try:
        spec = parse_spec(text)
        samples = sample_members(spec)
    except ParameterError as err:
        assert str(err) and "\n" not in str(err), str(err)
        return
    assert np.all(np.isfinite(samples.eps)) and np.all(samples.lock_length > 0)
