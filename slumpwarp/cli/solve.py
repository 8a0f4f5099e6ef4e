"""``slumpwarp solve``: deterministic runs, dimensionless (--eps), dimensional (--material) or
axisymmetric over a horizontal plane (--geometry axisymmetric --aspect-parameter A, eq. 2.21).

--snapshots T1 T2 ... records h, u, front and tip at those times (dimensionless, or seconds
with --material); --plot FILE.png draws the profiles (the deposits without --snapshots);
--animate FILE.gif|.mp4 animates one member's snapshots.

--initial uniform_layer --initial-depth H [--initial-velocity U] [--initial-extent A B]
[--disturbance POSITION WIDTH AMPLITUDE] [--at-rest], or --initial FILE (.npz/.npy/.csv: a
profile; .toml: an ``initial`` table as in an ensemble file) starts from another state than
the lock (core.initial_states; lock units x0, h0 also with --material).

--left {wall,open,periodic,inflow} --right {open,wall,periodic} [--inflow-depth H
--inflow-velocity U [--inflow-until T]] sets the chute's ends (core.boundaries; dimensionless,
also with --material; default: a wall at x = 0, an open end).

--viscosity NU adds the viscous term d/dx (nu h^(3/2) du/dx) with a constant nu >= 0 in lock
units (also with --material; core.viscosity). Default: none (the inviscid model). Gray &
Edwards' form needs the h_stop law (an ensemble variant): solve's Coulomb friction has
delta > slope, where that nu is negative."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..api import PAPER_FIELDS, contract_records, json_units
from ..core.parameters import MATERIALS, MemberParameters, Numerics, ParameterError, SlumpCase
from ..core import boundaries, initial_states, memory
from ..core.rheology import ClosureParameters
from ..core.viscosity import solve_viscosity
from ..core.solver import SlumpSolver, Status
from ..theory.analytic import expected_arrest_time
from .options import add_device, add_json, add_output

log = logging.getLogger(__name__)

DEFAULT_BOUNDARIES = boundaries.Boundaries().describe()

#: a progress bar appears once a solve has run this long (short solves stay quiet)
PROGRESS_DELAY_S = 1.0
#: without a terminal, with -v: a progress log line at most this often
PROGRESS_LOG_INTERVAL_S = 5.0


def progress_mode(args, stream=None) -> str:
    """"bar" (tqdm on a terminal), "log" (INFO lines: -v without a terminal) or "none" (-q, or
    no terminal without -v)."""
    stream = sys.stderr if stream is None else stream
    if getattr(args, "quiet", False):
        return "none"
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    if tty:
        return "bar"
    return "log" if getattr(args, "verbose", False) else "none"


def expected_stop_time(eps3, geometry: str = "planar") -> np.ndarray:
    """The planar model's arrest time (`theory.analytic.expected_arrest_time`): what a progress
    bar measures against. NaN where it does not apply (eps^3 <= 0: no arrest; axisymmetric)."""
    eps3 = np.asarray(eps3, dtype=float)
    if geometry != "planar":
        return np.full(eps3.shape, np.nan)
    return expected_arrest_time(eps3)


class SolveProgress:
    """Progress of one ``SlumpSolver.run`` on stderr, at each host synchronisation (its
    ``progress`` callback): the simulated time t of the least advanced running member against
    the model's expected arrest time (``expected_stop_time``; the bar) and the time limit, its
    step count, and how many members have stopped. A bar (tqdm) on a terminal, shown once the
    solve has run PROGRESS_DELAY_S; INFO log lines (every PROGRESS_LOG_INTERVAL_S) otherwise."""

    def __init__(self, solver: SlumpSolver, mode: str, time_unit: float = 1.0, unit: str = ""):
        self.solver, self.mode = solver, mode
        self.time_unit, self.unit = time_unit, unit
        self.expected = expected_stop_time(solver.members.eps3, solver.numerics.geometry)
        self.t0 = time.perf_counter()
        self.last_log = self.t0
        self.last_bar = self.t0
        self.bar = None  # made at the first call after PROGRESS_DELAY_S

    def state(self) -> dict:
        """t, expected arrest, limit and steps of the least advanced running member (by t
        over its expected arrest, else its limit), and the members stopped."""
        ms = self.solver.member_state
        t, t_max = ms.t.numpy(), ms.t_max.numpy()
        steps, status = ms.step.numpy(), ms.status.numpy()
        running = status == int(Status.RUNNING)
        n = status.size
        scale = np.where(np.isfinite(self.expected), np.minimum(self.expected, t_max), t_max)
        if running.any():
            idx = np.flatnonzero(running)
            k = int(idx[np.argmin(t[idx] / scale[idx])])
        else:
            k = int(np.argmax(t))
        return {"member": k, "t": float(t[k]), "t_max": float(t_max[k]), "expected": float(self.expected[k]),
                "fraction": float(min(t[k] / scale[k], 1.0)) if scale[k] > 0 else 0.0,
                "steps": int(steps[k]), "stopped": int(n - running.sum()), "members": int(n)}

    def text(self, st: dict) -> str:
        u = self.time_unit
        unit = f" {self.unit}" if self.unit else ""
        who = f"member {st['member']}: " if st["members"] > 1 else ""
        expected = (f"arrest expected near {st['expected'] * u:.4g}{unit}, " if math.isfinite(st["expected"])
                    else "")
        stopped = f", {st['stopped']} of {st['members']} stopped" if st["members"] > 1 else ""
        return (f"solve: {who}t = {st['t'] * u:.4g}{unit} ({expected}limit {st['t_max'] * u:.4g}{unit}), "
                f"step {st['steps']}{stopped}")

    def __call__(self, n_finished: int, n_members: int) -> None:
        if self.mode == "none":
            return
        now = time.perf_counter()
        if self.mode == "bar":
            if now - self.t0 < PROGRESS_DELAY_S or (self.bar is not None and now - self.last_bar < 0.1):
                return
            st = self.state()
            if self.bar is None:
                from tqdm import tqdm
                self.bar = tqdm(total=1000, initial=int(1000 * st["fraction"]), file=sys.stderr, leave=False,
                                dynamic_ncols=True, bar_format="{desc} |{bar}| {elapsed}", desc=self.text(st))
            self.last_bar = now
            self.bar.set_description_str(self.text(st), refresh=False)
            self.bar.n = int(1000 * st["fraction"])
            self.bar.refresh()
            return
        if now - self.last_log >= PROGRESS_LOG_INTERVAL_S:
            st = self.state()
            self.last_log = now
            log.info("%s (%.0f s)", self.text(st), now - self.t0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def solve_with_progress(args, members, numerics, device, snapshot_times=None, time_unit: float = 1.0,
                        unit: str = "", initial=None, closure=None):
    """``solver.solve`` with the progress of ``progress_mode(args)`` on stderr."""
    solver = SlumpSolver(members, numerics, device, snapshot_times=snapshot_times, initial=initial,
                         closure=closure)
    progress = SolveProgress(solver, progress_mode(args), time_unit, unit)
    try:
        return solver.run(progress=progress)
    finally:
        progress.close()

def add_numerics_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cells-per-lock", type=int, default=100, help="grid cells per lock length")
    p.add_argument("--cfl", type=float, default=0.45, help="CFL number, in (0, 0.5]")
    p.add_argument("--precision", choices=("float32", "float64"), default="float64")
    p.add_argument("--start-refinement", type=int, default=1, metavar="N",
                   help="step a lock release on N times finer cells up to t0 = START_CELLS dx and "
                        "average it onto the grid (1: no refined start; docs/numerics.md)")
    p.add_argument("--start-cells", type=float, default=10.0,
                   help="t0 of the refined start in cells: t0 = START_CELLS dx (default 10)")
    p.add_argument("--stop-discharge", type=float, default=Numerics.stop_discharge, metavar="Q",
                   help="the discharge threshold of t_bulk_stop, in h0 (K g cos(theta) h0)^(1/2), in [0, 1) "
                        f"(default {Numerics.stop_discharge:g}; 0: the last step with any motion)")
    add_device(p)


def numerics_from(args) -> Numerics:
    return Numerics(cells_per_lock=args.cells_per_lock, cfl=args.cfl, precision=args.precision,
                    start_refinement=args.start_refinement, start_cells=args.start_cells,
                    stop_discharge=args.stop_discharge)


def add_boundary_arguments(p: argparse.ArgumentParser) -> None:
    """The chute's ends (docs/ensembles.md, ``boundaries``), dimensionless also with --material."""
    g = p.add_argument_group("boundaries (default: a wall at x = 0, an open chute end)")
    g.add_argument("--left", choices=boundaries.LEFT_BOUNDARIES, default="wall",
                   help="x = 0: wall (default), open, periodic (with --right periodic) or inflow "
                        "(with --inflow-depth, --inflow-velocity)")
    g.add_argument("--right", choices=boundaries.RIGHT_BOUNDARIES, default="open",
                   help="the chute end: open (default), wall or periodic (with --left periodic)")
    g.add_argument("--inflow-depth", type=float, metavar="H", help="inflow: depth at x = 0 [h0], >= 0")
    g.add_argument("--inflow-velocity", type=float, metavar="U",
                   help="inflow: velocity at x = 0 (velocity scale), >= 0")
    g.add_argument("--inflow-until", type=float, metavar="T",
                   help="inflow: shut off at this time (dimensionless; default: never), then a wall")


INFLOW_ONLY = ("inflow_depth", "inflow_velocity", "inflow_until")


def boundaries_from(args) -> boundaries.Boundaries:
    """The Boundaries of the --left/--right/--inflow-* options (ParameterError naming the option)."""
    given = [_option(n) for n in INFLOW_ONLY if getattr(args, n, None) is not None]
    if args.left != "inflow" and given:
        raise ParameterError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} only with "
                             f"--left inflow (--left is {args.left!r})")
    if args.left == "inflow" and (args.inflow_depth is None or args.inflow_velocity is None):
        raise ParameterError("--left inflow needs --inflow-depth H and --inflow-velocity U (>= 0)")
    kwargs = {name: getattr(args, name) for name in INFLOW_ONLY if getattr(args, name) is not None}
    try:
        return boundaries.Boundaries(left=args.left, right=args.right, **kwargs)
    except ParameterError as err:
        text = str(err)
        for name in ("left", "right", *INFLOW_ONLY):
            text = text.replace(f"boundaries.{name}", _option(name))
        raise ParameterError(text) from None


INITIAL_CHOICES = ("lock", "uniform_layer")


def add_initial_arguments(p: argparse.ArgumentParser) -> None:
    """The initial state (docs/ensembles.md, ``initial``), in lock units (x/x0, h/h0)."""
    g = p.add_argument_group("initial state (lock units x0, h0; default: the lock released from rest)")
    g.add_argument("--initial", default="lock", metavar="{lock,uniform_layer,FILE}",
                   help="lock (default), uniform_layer (with --initial-depth), or FILE: a profile "
                        "x, h[, u] (.npz arrays, .npy columns, .csv with a header) or a .toml file "
                        "holding an initial table as in an ensemble file")
    g.add_argument("--initial-depth", type=float, metavar="H", help="uniform_layer: depth [h0]")
    g.add_argument("--initial-velocity", type=float, metavar="U", help="uniform_layer: velocity (default 0)")
    g.add_argument("--initial-extent", type=float, nargs=2, metavar=("START", "END"),
                   help="uniform_layer: the layer's span [x0] (default: the whole chute)")
    g.add_argument("--disturbance", type=float, nargs=3, metavar=("POSITION", "WIDTH", "AMPLITUDE"),
                   help="uniform_layer: a localized change of the depth [x0, x0, h0]")
    g.add_argument("--disturbance-shape", choices=initial_states.DISTURBANCE_SHAPES, default=None,
                   help="gaussian (default; WIDTH the standard deviation) or box (WIDTH its length)")
    g.add_argument("--at-rest", action="store_true",
                   help="the initial layer is a deposit at rest (its motion counts as a refailure)")


LAYER_ONLY = ("initial_depth", "initial_velocity", "initial_extent", "disturbance", "disturbance_shape")


def initial_from(args) -> initial_states.InitialCondition:
    """The initial-state description of the --initial options (ParameterError naming the option)."""
    kind = args.initial
    given = [_option(n) for n in LAYER_ONLY if getattr(args, n, None) is not None]
    if kind != "uniform_layer" and given:
        raise ParameterError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} only with "
                             f"--initial uniform_layer (--initial is {kind!r})")
    if kind == "lock":
        if args.at_rest:
            raise ParameterError("--at-rest applies only with --initial uniform_layer or a profile FILE")
        return initial_states.LockRelease()
    try:
        if kind == "uniform_layer":
            if args.initial_depth is None:
                raise ParameterError("--initial uniform_layer needs --initial-depth H (h0, >= 0)")
            d = args.disturbance
            if args.disturbance_shape is not None and d is None:
                raise ParameterError("--disturbance-shape needs --disturbance POSITION WIDTH AMPLITUDE")
            disturbance = None if d is None else initial_states.Disturbance(
                *d, shape=args.disturbance_shape or "gaussian")
            return initial_states.UniformLayer(
                depth=args.initial_depth, velocity=args.initial_velocity or 0.0,
                extent=None if args.initial_extent is None else tuple(args.initial_extent),
                disturbance=disturbance, at_rest=args.at_rest)
        path = Path(kind)
        if path.suffix.lower() == ".toml":
            return _initial_from_toml(path, args.at_rest)
        if path.suffix.lower() not in initial_states.PROFILE_SUFFIXES:
            raise ParameterError(f"--initial {kind!r} is unknown: lock, uniform_layer or a file "
                                 f"({', '.join(initial_states.PROFILE_SUFFIXES + ('.toml',))})")
        return initial_states.Profile.from_file(path, at_rest=args.at_rest)
    except ParameterError as err:
        text = str(err)
        raise ParameterError(text if text.startswith("--") or text.startswith("profile file") else
                             f"--initial: {text}") from None


def _initial_from_toml(path: Path, at_rest: bool) -> initial_states.InitialCondition:
    import tomllib
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as err:
        raise ParameterError(f"--initial {str(path)!r} cannot be read: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"--initial {str(path)!r}: malformed TOML: {err}") from None
    if "initial" not in doc:
        raise ParameterError(f"--initial {str(path)!r} has no initial table (initial = {{ kind = ... }})")
    table = dict(doc["initial"]) if isinstance(doc["initial"], dict) else doc["initial"]
    if at_rest and isinstance(table, dict):
        table.setdefault("at_rest", True)
    return initial_states.from_table(table, "initial.", path.resolve().parent)


def register(sub) -> None:
    p = sub.add_parser("solve", help="solve one or more deterministic slumps",
                       description="Dimensionless problem (2.8-2.9) with --eps, or a dimensional "
                                   "case with --material (SI units in the output).")
    p.add_argument("--eps", type=float, nargs="+", help="dimensionless runs, one member per eps")
    p.add_argument("--material", choices=sorted(MATERIALS), help="a Table I material")
    p.add_argument("--slope-deg", type=float, help="slope angle theta [deg]")
    p.add_argument("--lock-length", type=float, help="x0 [m]")
    p.add_argument("--lock-height", type=float, help="h0 [m]")
    p.add_argument("--area", type=float, help="lock area per unit width x0*h0 [m^2] (with --aspect-ratio)")
    p.add_argument("--aspect-ratio", type=float, help="a = h0/x0 (with --area)")
    p.add_argument("--chute-length", type=float, default=None, help="chute length [m] (default 3)")
    p.add_argument("--delta-deg", type=float, help="override the material's bed friction angle")
    p.add_argument("--phi-deg", type=float, help="override the material's internal friction angle")
    p.add_argument("--K", type=float, help="fixed Earth-pressure coefficient (default: eq. 2.11)")
    p.add_argument("--K-mode", choices=("active", "passive"), default=None,
                   help="branch of eq. 2.11 when --K is not given (default active)")
    p.add_argument("--geometry", choices=("planar", "axisymmetric"), default=None,
                   help="planar (default) or axisymmetric: radial slump over a horizontal plane "
                        "(eq. 2.21), with --aspect-parameter")
    p.add_argument("--aspect-parameter", type=float, nargs="+", metavar="A",
                   help="A = K h0 / (r0 tan delta), one axisymmetric member per value")
    add_numerics_arguments(p)
    add_initial_arguments(p)
    add_boundary_arguments(p)
    p.add_argument("--viscosity", metavar="NU",
                   help="add the viscous term d/dx (nu h^(3/2) du/dx) with a constant nu >= 0 in lock units "
                        "(nu / (x0 (K g cos theta)^(1/2)), also with --material; core/viscosity.py). "
                        "Default: none (the inviscid model, bit for bit)")
    p.add_argument("--snapshots", type=float, nargs="+", metavar="T",
                   help="record profiles at these times (dimensionless; seconds with --material)")
    add_json(p)
    p.add_argument("--no-deposit", action="store_true", help="leave the deposit profile out of --json")
    add_output(p, "--plot", "FILE.png", "draw the snapshot profiles (or the deposits)")
    add_output(p, "--animate", "FILE.gif", "animate the snapshots of one member "
                                           "(.gif: pillow; .mp4: needs ffmpeg)")
    p.add_argument("--animate-member", type=int, default=0, help="member to animate (default 0)")
    p.set_defaults(func=run_solve)


def _check_output_path(path: str | None, option: str, suffixes: tuple[str, ...]) -> None:
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ParameterError(f"{option} {path}: suffix must be one of {', '.join(suffixes)}")
    if p.parent != Path("") and not p.parent.is_dir():
        raise ParameterError(f"{option} {path}: directory {p.parent} does not exist")
    from ..ensemble.storage import probe_writable
    if p.is_dir():
        raise ParameterError(f"{option} {path} is a directory")
    if not probe_writable(p.parent if p.parent != Path("") else Path(".")):
        raise ParameterError(f"{option} {path}: directory {p.parent if p.parent != Path('') else Path('.')} "
                             "is not writable")


# options that only a dimensional case (--material) uses: refused elsewhere, not ignored
MATERIAL_ONLY = ("slope_deg", "lock_length", "lock_height", "area", "aspect_ratio", "chute_length",
                 "delta_deg", "phi_deg", "K", "K_mode")


def _option(name: str) -> str:
    return "--" + name.replace("_", "-") if name != "K_mode" else "--K-mode"


def viscosity_from(args, n_members: int, numerics: Numerics):
    """Each member's nu in lock units from --viscosity NU (None without it; ParameterError naming
    the option and its range)."""
    if args.viscosity is None:
        return None
    if args.viscosity == "gray_edwards":
        raise ParameterError("--viscosity gray_edwards is not offered by solve: its Coulomb friction needs "
                             "delta > slope_deg, where Gray & Edwards' nu is negative (it is positive only "
                             "for delta_1 < slope_deg <= delta_2); use viscosity = 'gray_edwards' in an "
                             "ensemble variant with law 'pouliquen' or 'hysteresis', or give --viscosity a "
                             "number (nu in lock units, e.g. from slumpwarp.core.viscosity.gray_edwards_viscosity)")
    try:
        value = float(args.viscosity)
    except ValueError:
        raise ParameterError(f"--viscosity {args.viscosity!r} is not a number: nu >= 0 in lock units") from None
    nu = solve_viscosity(value, None, n_members, name="--viscosity")
    if numerics.geometry != "planar" and np.any(nu > 0):
        raise ParameterError("--viscosity applies only to the planar geometry (the viscous term is "
                             "d/dx (nu h^(3/2) du/dx)); --geometry is axisymmetric")
    return nu


def _refuse_inapplicable(args, axisymmetric: bool) -> None:
    if args.material is not None:
        if args.K is not None and args.K_mode is not None:
            raise ParameterError("--K (a fixed coefficient) and --K-mode (a branch of eq. 2.11) "
                                 "exclude each other")
        return
    given = [_option(n) for n in MATERIAL_ONLY if getattr(args, n, None) is not None]
    if given:
        mode, what = (("--aspect-parameter", "A") if axisymmetric else ("--eps", "eps"))
        raise ParameterError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} only with "
                             f"--material (a dimensional case); {mode} solves the dimensionless "
                             f"problem, whose only input is {what}")


def run_solve(args) -> int:
    numerics = replace(numerics_from(args), boundaries=boundaries_from(args))
    axisymmetric = args.geometry == "axisymmetric" or (args.geometry is None and args.aspect_parameter)
    chosen = sum(v is not None for v in (args.eps, args.material, args.aspect_parameter))
    if chosen != 1:
        raise ParameterError("give one of --eps (dimensionless), --material (dimensional) or "
                             "--geometry axisymmetric --aspect-parameter A")
    if axisymmetric and args.aspect_parameter is None:
        raise ParameterError("--geometry axisymmetric needs --aspect-parameter A (and no --eps/--material)")
    if args.aspect_parameter is not None and not axisymmetric:
        raise ParameterError("--aspect-parameter is for --geometry axisymmetric only")
    _refuse_inapplicable(args, bool(axisymmetric))
    _check_output_path(args.plot, "--plot", (".png", ".pdf", ".svg"))
    _check_output_path(args.animate, "--animate", (".gif", ".mp4"))
    if args.animate and not args.snapshots:
        raise ParameterError("--animate needs --snapshots T1 T2 ... (the frames)")
    initial = initial_from(args)
    extra = []
    scales = None
    A = None
    times = None if args.snapshots is None else np.asarray(args.snapshots, dtype=float)
    if times is not None and (not np.all(np.isfinite(times)) or np.any(times < 0)):
        raise ParameterError("--snapshots: times must be finite and >= 0")
    if args.aspect_parameter is not None:
        A = np.asarray(args.aspect_parameter, dtype=float)
        members = MemberParameters.from_aspect_parameter(A)
        numerics = replace(numerics, geometry="axisymmetric")
    elif args.eps is not None:
        members = MemberParameters.from_eps(args.eps)
    else:
        for name in ("slope_deg",):
            if getattr(args, name) is None:
                raise ParameterError(f"--{name.replace('_', '-')} is required with --material")
        case = SlumpCase.from_material(
            args.material, args.slope_deg, lock_length=args.lock_length,
            lock_height=args.lock_height, area=args.area, aspect_ratio=args.aspect_ratio,
            delta_deg=args.delta_deg, phi_deg=args.phi_deg,
            chute_length=3.0 if args.chute_length is None else args.chute_length,
            K_mode="fixed" if args.K is not None else (args.K_mode or "active"), K_value=args.K)
        members = MemberParameters.from_cases([case])
        scales = [case.scales]
        extra = [{"K": case.K, "eps": case.eps, "material": case.material}]
        if times is not None:
            times = times / float(case.scales.time)  # seconds -> the solver's time unit
    if not 0 <= args.animate_member < members.n_members:
        raise ParameterError(f"--animate-member = {args.animate_member} is outside [0, {members.n_members - 1}]")
    nu = viscosity_from(args, members.n_members, numerics)
    memory.check_solve_fits(members, numerics, args.device, 0 if times is None else times.size,
                            what=f"solve ({members.n_members} member(s))", viscous=nu is not None)
    result = solve_with_progress(args, members, numerics, args.device, snapshot_times=times,
                                 time_unit=float(scales[0].time) if scales else 1.0, unit="s" if scales else "",
                                 initial=initial,
                                 closure=None if nu is None else ClosureParameters(viscosity=nu))
    records = contract_records(result, scales, A, include_deposit=not args.no_deposit)
    for rec, more in zip(records, extra):
        rec.update(more)
    for k, rec in enumerate(records):
        rec["initial_state"] = initial_states.describe(initial)
        rec["boundaries"] = numerics.boundaries.describe()
        if nu is not None:  # nu of the viscous term, lock units
            rec["viscosity"] = float(nu[k])
    # the results first: a figure that then fails to write never loses them
    _print_results(args, result, records, scales, A, numerics.stop_discharge)
    if args.plot or args.animate:
        sys.stdout.flush()
        try:
            _write_figures(args, result, scales, A)
        except Exception as err:  # noqa: BLE001 - a figure fault after the results: one line, exit 1
            target = args.plot if args.plot else args.animate
            why = f"{err.strerror}" if isinstance(err, OSError) and err.strerror else f"{type(err).__name__}: {err}"
            print(f"slumpwarp solve: error: the results are printed above, but {target} could not be "
                  f"written ({why})", file=sys.stderr)
            return 1
    return 0


RUNOUT_DEFINITIONS = {
    "runout": "runout: far edge of the last cell deeper than the depth threshold",
    "runout_mass99": "runout_mass99: the radius (position) within which 99% of the mass lies "
                     "(mass weighted by r dr when axisymmetric)",
}


T_BULK_STOP_DEFINITION = ("t_bulk_stop: the end of the last step in which some cell's discharge |q| = h|u| "
                          "exceeded stop_discharge h0 (K g cos(theta) h0)^(1/2) (a grid-converged stop "
                          "time; null where t_stop is)")


def _print_results(args, result, records, scales, A, stop_discharge: float) -> None:
    if args.json:
        json.dump({"unit_system": "SI variants beside the paper's units" if scales else "dimensionless",
                   "units": json_units(bool(scales)), "unit_contract": "docs/data.md",
                   "definitions": {**RUNOUT_DEFINITIONS, "runout_threshold": result.runout_threshold,
                                   "t_bulk_stop": T_BULK_STOP_DEFINITION, "stop_discharge": stop_discharge,
                                   "runout_axisymmetric": "runout_mass99 (mass-based); the depth "
                                   "threshold falls inside a radially thinning layer's mass"},
                   "precision": result.precision, "device": result.device, "geometry": result.geometry,
                   "members": records}, sys.stdout)
        sys.stdout.write("\n")
        return
    units = "m, s" if scales else "dimensionless"
    print(f"# {len(records)} member(s), {result.precision} on {result.device}; units: {units}; "
          f"geometry: {result.geometry}")
    if records and records[0].get("initial_state", "lock") != "lock":
        print(f"# initial state: {records[0]['initial_state']} (lock units x0, h0)")
    if records and records[0].get("boundaries", DEFAULT_BOUNDARIES) != DEFAULT_BOUNDARIES:
        print(f"# boundaries: {records[0]['boundaries']} (dimensionless)")
    if args.viscosity is not None:
        values = ", ".join(f"{rec['viscosity']:.6g}" for rec in records)
        print(f"# viscosity ({args.viscosity}): nu = {values} (lock units, per member)")
    first = "aspect_parameter" if A is not None else "eps"
    # axisymmetric: the mass-based runout first; the depth threshold is kept and explained below
    order = (("h_inf", "runout_mass99", "runout") if result.geometry == "axisymmetric"
             else ("h_inf", "runout", "runout_mass99"))
    names = [PAPER_FIELDS[n][1] if scales else n for n in (*order, "t_wall_arrest", "t_stop", "t_bulk_stop")]
    header = (first, *names, "mass_error", "status")
    w = max(13, *(len(h) for h in header))
    print("  ".join(f"{h:>{w}}" for h in header))
    for rec in records:
        cells = [rec[k] for k in header]
        print("  ".join(f"{c:>{w}}" if isinstance(c, str) else
                        (f"{'-':>{w}}" if c is None else f"{c:{w}.6g}") for c in cells))
    if result.geometry == "axisymmetric":
        print(f"# {RUNOUT_DEFINITIONS['runout_mass99']}; {RUNOUT_DEFINITIONS['runout']} "
              f"(threshold {result.runout_threshold:g} h0): a radially thinning layer falls below it well "
              f"inside its mass, so read runout_mass99 as the axisymmetric runout")
    if result.snapshots is not None:
        print(f"# front positions (threshold {result.runout_threshold:g} h0; "
              f"{'m' if scales else 'x0'}) at the snapshot times ({'s' if scales else 'dimensionless'})")
        print("  ".join([f"{'t':>13}"] + [f"{'member ' + str(k):>13}" for k in range(len(records))]))
        for j in range(result.snapshots.times.size):
            row = [rec["snapshots"][j] for rec in records]
            cells = [row[0]["t"]] + [r["front"] for r in row]
            print("  ".join(f"{'-':>13}" if c is None else f"{c:13.6g}" for c in cells))


def _member_label(result, k: int, A) -> str:
    return f"A = {A[k]:g}" if A is not None else f"eps = {result.eps[k]:.4g}"


def _write_figures(args, result, scales, A) -> None:
    from ..analysis import evolution

    radial = result.geometry == "axisymmetric"
    snap = result.snapshots
    if snap is not None:
        series = [evolution.ProfileSeries.from_snapshots(snap, k, scales[k] if scales else None,
                                                         label=_member_label(result, k, A), radial=radial)
                  for k in range(result.n_members)]
    else:  # no snapshots: the final deposits, one panel per member
        series = [evolution.ProfileSeries.from_deposit(result, k, scales[k] if scales else None,
                                                       label=_member_label(result, k, A), radial=radial)
                  for k in range(result.n_members)]
    if args.plot:
        fig = evolution.profiles_figure(series)
        fig.savefig(args.plot, dpi=evolution.DPI)
    if args.animate:
        evolution.save_animation(evolution.evolution_animation(series[args.animate_member]), args.animate)
