"""Initial states of a member's layer, described and then built as cell values on its grid.

    solve(members, numerics, initial=UniformLayer(depth=1.0, velocity=0.0,
                                                  disturbance=Disturbance(3.0, 0.2, 0.05)))

Three descriptions, all in the solver's dimensionless units (x in lock lengths x0, depths in
lock heights h0, velocities in the velocity scale sqrt(K g cos(theta) h0)):

- ``LockRelease``: the dam-break lock h = 1 on 0 < x < 1, at rest (the default; the solver
  builds it itself, so a lock description changes no bit).
- ``UniformLayer``: depth and velocity over ``extent`` (default: the whole chute), dry
  elsewhere, plus an optional localized ``Disturbance`` of the depth (a Gaussian or a box).
- ``Profile``: h(x) and u(x) at nodes, from Python arrays or a .npy/.npz/.csv file.

Every description is built *conservatively*: a cell holds the average over the cell of the
described depth (and of the described discharge q = h u), so the built layer's mass is the
exact integral of the description to round-off. For a ``Profile`` the described functions are
the piecewise-linear interpolants of h and of q = h u through the nodes (dry outside the
nodes' span), so its mass is the trapezoid rule over the nodes. The averages are over x: in
axisymmetric geometry the mass (weighted by r) is the integral of a cell-wise constant layer.

``at_rest = true`` states that the initial layer is a deposit that has come to rest (its later
motion counts as a refailure: the solver's ``initial_deposit``); it needs zero velocity.
Bad input is a ParameterError naming the parameter and its allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from .parameters import ParameterError

InitialKind = Literal["lock", "uniform_layer", "profile"]
INITIAL_KINDS = ("lock", "uniform_layer", "profile")
DisturbanceShape = Literal["gaussian", "box"]
DISTURBANCE_SHAPES = ("gaussian", "box")
PROFILE_SUFFIXES = (".npy", ".npz", ".csv")


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {v:g} is outside the allowed range (-inf, inf): it must be finite")
    return v


# --------------------------------------------------------------------------- descriptions


@dataclass(frozen=True)
class Disturbance:
    """A localized change of the depth by ``amplitude`` [h0] centred at ``position`` [x0].

    ``shape = "gaussian"``: amplitude exp(-(x - position)^2 / (2 width^2)) (``width`` is the
    standard deviation); ``"box"``: amplitude on |x - position| < width / 2."""

    position: float
    width: float
    amplitude: float
    shape: DisturbanceShape = "gaussian"

    def __post_init__(self):
        for name in ("position", "width", "amplitude"):
            object.__setattr__(self, name, _finite(f"disturbance.{name}", getattr(self, name)))
        if not self.width > 0:
            raise ParameterError(f"disturbance.width = {self.width:g} is outside the allowed range (0, inf)")
        if self.shape not in DISTURBANCE_SHAPES:
            raise ParameterError(f"disturbance.shape = {self.shape!r} is unknown; allowed: "
                                 f"{', '.join(DISTURBANCE_SHAPES)}")

    def integral(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The disturbance's integral over [a, b] (a <= b, arrays of one shape)."""
        if self.shape == "box":
            lo = np.maximum(a, self.position - 0.5 * self.width)
            hi = np.minimum(b, self.position + 0.5 * self.width)
            return self.amplitude * np.maximum(hi - lo, 0.0)
        from scipy.special import erf  # scipy: a dependency already; imported where it is used

        s = self.width * math.sqrt(2.0)
        return (self.amplitude * self.width * math.sqrt(0.5 * math.pi)
                * (erf((b - self.position) / s) - erf((a - self.position) / s)))


@dataclass(frozen=True)
class LockRelease:
    """The dam-break lock: h = 1 on 0 < x < 1, at rest (the solver's default)."""

    kind: ClassVar[str] = "lock"
    at_rest: ClassVar[bool] = False


@dataclass(frozen=True)
class UniformLayer:
    """Depth ``depth`` [h0] moving at ``velocity`` over ``extent`` = (start, end) [x0] (None:
    the whole chute, 0 to its end), dry elsewhere; ``disturbance`` adds to the depth inside
    the extent. ``at_rest``: the layer is a deposit that has come to rest (velocity 0)."""

    depth: float
    velocity: float = 0.0
    extent: tuple[float, float] | None = None
    disturbance: Disturbance | None = None
    at_rest: bool = False
    kind: ClassVar[str] = "uniform_layer"

    def __post_init__(self):
        object.__setattr__(self, "depth", _finite("depth", self.depth))
        object.__setattr__(self, "velocity", _finite("velocity", self.velocity))
        if self.depth < 0:
            raise ParameterError(f"depth = {self.depth:g} is outside the allowed range [0, inf)")
        if self.extent is not None:
            if len(self.extent) != 2:
                raise ParameterError(f"extent = {self.extent!r} must be [start, end] in lock lengths")
            start, end = (_finite(f"extent[{i}]", v) for i, v in enumerate(self.extent))
            if start < 0:
                raise ParameterError(f"extent[0] = {start:g} is outside the allowed range [0, inf) "
                                     "(x = 0 is the back wall)")
            if not end > start:
                raise ParameterError(f"extent[1] = {end:g} is outside the allowed range ({start:g}, "
                                     "chute end]: it must exceed extent[0]")
            object.__setattr__(self, "extent", (start, end))
        d = self.disturbance
        if d is not None and d.amplitude < -self.depth:
            raise ParameterError(f"disturbance.amplitude = {d.amplitude:g} is outside the allowed range "
                                 f"[{-self.depth:g}, inf): the depth {self.depth:g} + amplitude must be >= 0")
        _check_at_rest(self.at_rest, self.velocity != 0)

    def depth_average(self, a: np.ndarray, b: np.ndarray, chute_end: np.ndarray) -> np.ndarray:
        """The depth's average over [a, b] (a < b; arrays of one shape; ``chute_end``
        broadcasts with them and closes the default extent). An interval inside the extent
        gets exactly ``depth`` (plus the disturbance): its covered fraction is 1, not
        (b - a) / (b - a) rounded, so that a uniform layer is uniform to the last bit."""
        start, end = (0.0, chute_end) if self.extent is None else self.extent
        lo, hi = np.maximum(a, start), np.minimum(b, end)
        hi = np.maximum(hi, lo)  # cells outside the extent: an empty interval
        inside = (a >= start) & (b <= end)
        out = self.depth * np.where(inside, 1.0, (hi - lo) / (b - a))
        if self.disturbance is not None:
            out = out + self.disturbance.integral(lo, hi) / (b - a)
        return out


@dataclass(frozen=True)
class Profile:
    """Depth h [h0] and velocity u at the nodes x [x0] (strictly increasing, >= 0), dry
    outside [x[0], x[-1]]. Values are kept as tuples, so that descriptions compare and hash.
    ``source``: where they came from (a file name, or "arrays"). ``at_rest``: the layer is a
    deposit that has come to rest (u = 0)."""

    x: tuple[float, ...]
    h: tuple[float, ...]
    u: tuple[float, ...]
    source: str = field(default="arrays", compare=False)  # the same values from elsewhere: the same state
    at_rest: bool = False
    kind: ClassVar[str] = "profile"

    def __post_init__(self):
        x, h = np.asarray(self.x, dtype=float).ravel(), np.asarray(self.h, dtype=float).ravel()
        u = np.zeros_like(h) if self.u is None else np.asarray(self.u, dtype=float).ravel()
        where = f" ({self.source})" if self.source != "arrays" else ""
        if x.size < 2:
            raise ParameterError(f"profile x{where} has {x.size} node(s); at least 2 are needed")
        for name, v in (("h", h), ("u", u)):
            if v.size != x.size:
                raise ParameterError(f"profile {name}{where} has {v.size} values for {x.size} nodes x")
        for name, v in (("x", x), ("h", h), ("u", u)):
            if not np.all(np.isfinite(v)):
                k = int(np.argmax(~np.isfinite(v)))
                raise ParameterError(f"profile {name}[{k}]{where} = {v[k]:g} is outside the allowed range "
                                     "(-inf, inf): values must be finite")
        if x[0] < 0:
            raise ParameterError(f"profile x[0]{where} = {x[0]:g} is outside the allowed range [0, chute end] "
                                 "(x = 0 is the back wall)")
        if np.any(np.diff(x) <= 0):
            k = int(np.argmax(np.diff(x) <= 0)) + 1
            raise ParameterError(f"profile x[{k}]{where} = {x[k]:g} must exceed x[{k - 1}] = {x[k - 1]:g}: "
                                 "nodes are strictly increasing")
        if np.any(h < 0):
            k = int(np.argmax(h < 0))
            raise ParameterError(f"profile h[{k}]{where} = {h[k]:g} is outside the allowed range [0, inf)")
        _check_at_rest(self.at_rest, bool(np.any(u != 0)))
        for name, v in (("x", x), ("h", h), ("u", u)):
            object.__setattr__(self, name, tuple(float(t) for t in v))

    @classmethod
    def from_arrays(cls, x, h, u=None, at_rest: bool = False) -> "Profile":
        """A profile from Python arrays (u: 0 where not given)."""
        return cls(x=x, h=h, u=u, at_rest=at_rest)

    @classmethod
    def from_file(cls, path: str | Path, at_rest: bool = False) -> "Profile":
        """A profile from a file: ``.npz`` with arrays ``x``, ``h`` and optionally ``u``; ``.npy``
        with a (node, 2 or 3) array of columns x, h[, u]; ``.csv`` with a header line naming the
        columns x, h and optionally u (lines starting with # are comments)."""
        x, h, u = read_profile_file(path)
        return cls(x=x, h=h, u=u, source=str(path), at_rest=at_rest)

    def discharge_nodes(self) -> np.ndarray:
        return np.asarray(self.h) * np.asarray(self.u)


InitialCondition = LockRelease | UniformLayer | Profile


def _check_at_rest(at_rest, moving: bool) -> None:
    if not isinstance(at_rest, (bool, np.bool_)):
        raise ParameterError(f"at_rest = {at_rest!r} must be true or false")
    if at_rest and moving:
        raise ParameterError("at_rest = true states a deposit at rest: its velocity must be 0 everywhere")


def read_profile_file(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(x, h, u or None) from a .npy, .npz or .csv file (see Profile.from_file)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in PROFILE_SUFFIXES:
        raise ParameterError(f"profile file {str(path)!r}: suffix must be one of {', '.join(PROFILE_SUFFIXES)}")
    if not path.is_file():
        raise ParameterError(f"profile file {str(path)!r} does not exist")
    try:
        if suffix == ".npz":
            with np.load(path) as data:
                missing = [k for k in ("x", "h") if k not in data]
                if missing:
                    raise ParameterError(f"profile file {str(path)!r} lacks array(s) {', '.join(missing)} "
                                         f"(has {', '.join(data.files) or 'none'}; needs x, h and optionally u)")
                return data["x"], data["h"], data["u"] if "u" in data else None
        if suffix == ".npy":
            table = np.load(path)
            if table.ndim != 2 or table.shape[1] not in (2, 3):
                raise ParameterError(f"profile file {str(path)!r} holds an array of shape {table.shape}; "
                                     "needs (node, 2) or (node, 3): columns x, h[, u]")
            return table[:, 0], table[:, 1], table[:, 2] if table.shape[1] == 3 else None
        return _read_profile_csv(path)
    except (OSError, ValueError) as err:
        if isinstance(err, ParameterError):
            raise
        raise ParameterError(f"profile file {str(path)!r} cannot be read: {err}") from None


def _read_profile_csv(path: Path):
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(f"profile file {str(path)!r} has no header line (columns x, h[, u])")
    names = [n.strip() for n in lines[0].split(",")]
    missing = [k for k in ("x", "h") if k not in names]
    if missing:
        raise ParameterError(f"profile file {str(path)!r} lacks column(s) {', '.join(missing)} "
                             f"(header: {', '.join(names)}; needs x, h and optionally u)")
    rows = []
    for k, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(names):
            raise ParameterError(f"profile file {str(path)!r}: data line {k} has {len(cells)} values "
                                 f"for {len(names)} columns")
        rows.append([float(c) for c in cells])
    table = np.asarray(rows, dtype=float).reshape(-1, len(names))
    col = {n: table[:, i] for i, n in enumerate(names)}
    return col["x"], col["h"], col.get("u")


# --------------------------------------------------------------------------- building on a grid


def grid_cells(domain_length: np.ndarray, cells_per_lock: int) -> np.ndarray:
    """Cells of each member's grid, shape (member,): its chute end in cells (at least the lock)."""
    return np.maximum(np.rint(domain_length * cells_per_lock), cells_per_lock).astype(np.int32)


def lock_depth(n_members: int, n_max: int, cells_per_lock: int, dtype) -> np.ndarray:
    """The dam-break lock h = 1 on the first cells_per_lock cells, shape (member, cell)."""
    h0 = np.zeros((n_members, n_max), dtype=dtype)
    h0[:, :cells_per_lock] = 1.0
    return h0


def build_layer(initial: InitialCondition, n_cells: np.ndarray, cells_per_lock: int, n_max: int | None = None,
                dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """(h, q) of each member, shape (member, cell): the cell averages of ``initial`` on grids
    of ``n_cells`` cells of width 1 / cells_per_lock (padded with dry cells to ``n_max``).
    Raises ParameterError where the description reaches past a member's chute end."""
    n_cells = np.atleast_1d(np.asarray(n_cells, dtype=np.int64))
    n, n_max = n_cells.size, int(n_cells.max()) if n_max is None else int(n_max)
    dx = 1.0 / cells_per_lock
    if isinstance(initial, LockRelease):
        return lock_depth(n, n_max, cells_per_lock, dtype), np.zeros((n, n_max), dtype=dtype)
    faces = np.arange(n_max + 1) * dx
    chute_end = (n_cells * dx)[:, None]
    check_within_chute(initial, float(chute_end.min()))
    a, b = faces[None, :-1], faces[None, 1:]
    if isinstance(initial, UniformLayer):
        h = initial.depth_average(np.broadcast_to(a, (n, n_max)), np.broadcast_to(b, (n, n_max)), chute_end)
        q = initial.velocity * h
    elif isinstance(initial, Profile):
        x = np.asarray(initial.x)
        h = np.broadcast_to(_cell_averages(x, np.asarray(initial.h), faces), (n, n_max))
        q = np.broadcast_to(_cell_averages(x, initial.discharge_nodes(), faces), (n, n_max))
    else:
        raise ParameterError(f"initial state {initial!r} is unknown; allowed kinds: {', '.join(INITIAL_KINDS)}")
    outside = np.arange(n_max)[None, :] >= n_cells[:, None]
    h = np.where(outside, 0.0, h)
    q = np.where(outside, 0.0, q)
    return h.astype(dtype), q.astype(dtype)


def check_within_chute(initial: InitialCondition, chute_end: float) -> None:
    """The description ends at or before ``chute_end`` [x0] (the shortest member's grid end)."""
    tol = 1e-9 * max(chute_end, 1.0)
    if isinstance(initial, UniformLayer) and initial.extent is not None and initial.extent[1] > chute_end + tol:
        raise ParameterError(f"extent[1] = {initial.extent[1]:g} is outside the allowed range "
                             f"({initial.extent[0]:g}, {chute_end:g}]: the chute ends at {chute_end:g} lock lengths")
    if isinstance(initial, Profile) and initial.x[-1] > chute_end + tol:
        where = f" ({initial.source})" if initial.source != "arrays" else ""
        raise ParameterError(f"profile x[-1]{where} = {initial.x[-1]:g} is outside the allowed range "
                             f"[0, {chute_end:g}]: the chute ends at {chute_end:g} lock lengths")


def _cell_averages(x: np.ndarray, f: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Averages over the cells between ``faces`` of the piecewise-linear interpolant of f at
    nodes x, zero outside [x[0], x[-1]]: differences of its exact integral from x[0]."""
    integral = _linear_integral(x, f, np.clip(faces, x[0], x[-1]))
    return np.diff(integral) / np.diff(faces)


def _linear_integral(x: np.ndarray, f: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The integral from x[0] to s (x[0] <= s <= x[-1]) of the piecewise-linear interpolant."""
    nodes = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x))])
    k = np.clip(np.searchsorted(x, s, side="right") - 1, 0, x.size - 2)
    d = s - x[k]
    slope = (f[k + 1] - f[k]) / (x[k + 1] - x[k])
    return nodes[k] + f[k] * d + 0.5 * slope * d * d


def layer_integral(initial: InitialCondition, start: float, end: float) -> float:
    """The exact integral of the described depth over [start, end] (a test oracle and the
    mass a description holds; end: the chute end for the default extent)."""
    if isinstance(initial, LockRelease):
        return max(min(end, 1.0) - max(start, 0.0), 0.0)
    if isinstance(initial, UniformLayer):
        return float(initial.depth_average(np.array([start]), np.array([end]), np.array([end]))[0]
                     * (end - start))
    x = np.asarray(initial.x)
    lo, hi = np.clip([start, end], x[0], x[-1])
    return float(np.diff(_linear_integral(x, np.asarray(initial.h), np.array([lo, hi])))[0])


def solver_arguments(initial: InitialCondition | None, n_cells: np.ndarray, cells_per_lock: int,
                     n_max: int | None = None, dtype=np.float64) -> dict:
    """The SlumpSolver keyword arguments of an initial state: none for the lock (the solver's
    own default, bit for bit), else initial_depth, initial_discharge and initial_deposit."""
    if initial is None or isinstance(initial, LockRelease):
        return {}
    h, q = build_layer(initial, n_cells, cells_per_lock, n_max, dtype)
    return {"initial_depth": h, "initial_discharge": q, "initial_deposit": bool(initial.at_rest)}


def describe(initial: InitialCondition | None) -> str:
    """One line naming the initial state (stored with an ensemble's results)."""
    if initial is None or isinstance(initial, LockRelease):
        return "lock"
    if isinstance(initial, UniformLayer):
        text = f"uniform_layer depth={initial.depth:g} velocity={initial.velocity:g}"
        if initial.extent is not None:
            text += f" extent=[{initial.extent[0]:g}, {initial.extent[1]:g}]"
        d = initial.disturbance
        if d is not None:
            text += f" disturbance={d.shape}(position={d.position:g}, width={d.width:g}, amplitude={d.amplitude:g})"
    else:
        text = f"profile {initial.source} ({len(initial.x)} nodes)"
    return text + (" at_rest" if initial.at_rest else "")


def from_table(table, where: str = "initial.", base_dir: Path | None = None) -> InitialCondition:
    """A description from a TOML/JSON-like table (docs/ensembles.md, ``initial``): ``kind`` =
    "lock", "uniform_layer" (depth, velocity, extent, disturbance, at_rest) or "profile"
    (``file``, relative to ``base_dir``, or ``x``, ``h``, ``u`` lists; at_rest)."""
    if not isinstance(table, dict):
        raise ParameterError(f"{where.rstrip('.')} must be a table with a key 'kind' ({', '.join(INITIAL_KINDS)})")
    kind = table.get("kind")
    keys = {"lock": ("kind",),
            "uniform_layer": ("kind", "depth", "velocity", "extent", "disturbance", "at_rest"),
            "profile": ("kind", "file", "x", "h", "u", "at_rest")}
    if kind not in keys:
        raise ParameterError(f"{where}kind = {kind!r} is unknown; allowed: {', '.join(INITIAL_KINDS)}")
    unknown = [k for k in table if k not in keys[kind]]
    if unknown:
        raise ParameterError(f"unknown key {where}{unknown[0]!r} for kind = {kind!r}; allowed: "
                             f"{', '.join(keys[kind])}")
    try:
        if kind == "lock":
            return LockRelease()
        at_rest = table.get("at_rest", False)
        if kind == "uniform_layer":
            if "depth" not in table:
                raise ParameterError("depth is required (a number in [0, inf), lock heights)")
            d = table.get("disturbance")
            if d is not None:
                if not isinstance(d, dict):
                    raise ParameterError("disturbance must be a table { position, width, amplitude, shape }")
                bad = [k for k in d if k not in ("position", "width", "amplitude", "shape")]
                if bad:
                    raise ParameterError(f"unknown key disturbance.{bad[0]!r}; allowed: position, width, "
                                         "amplitude, shape")
                missing = [k for k in ("position", "width", "amplitude") if k not in d]
                if missing:
                    raise ParameterError(f"disturbance.{missing[0]} is required")
                d = Disturbance(**d)
            extent = table.get("extent")
            if extent is not None and not isinstance(extent, (list, tuple)):
                raise ParameterError(f"extent = {extent!r} must be [start, end] in lock lengths")
            return UniformLayer(depth=table["depth"], velocity=table.get("velocity", 0.0),
                                extent=None if extent is None else tuple(extent), disturbance=d,
                                at_rest=at_rest)
        if "file" in table:
            if any(k in table for k in ("x", "h", "u")):
                raise ParameterError("give file or the lists x, h (and u), not both")
            path = Path(table["file"])
            if base_dir is not None and not path.is_absolute():
                path = base_dir / path
            return Profile.from_file(path, at_rest=at_rest)
        missing = [k for k in ("x", "h") if k not in table]
        if missing:
            raise ParameterError(f"{missing[0]} is required (or file = PATH)")
        return Profile.from_arrays(table["x"], table["h"], table.get("u"), at_rest=at_rest)
    except ParameterError as err:
        text = str(err)
        if text.startswith("profile file") or text.startswith(where):
            raise
        raise ParameterError(f"{where}{text}") from None
