"""The on-board planner's plan library: solved offline over a box of start poses, cached.

A library holds the tracked plan (:func:`sheetsteer.planning.cache.plan_of`, the one
``reference = "optimal"`` tracks) of every node of a rectilinear grid of start
poses (:class:`Box`, offsets from the target), packed into the flat array that
:mod:`sheetsteer.planning.onboard_kernel` reads.  It depends on the parameters
in :func:`fingerprint` and nothing else; their hash names the cache file, and
:meth:`Library.check` refuses a scenario that differs in any of them (the
exported controller's ``init`` does the same with the hash in its header).

Building solves two NLPs per node (the optimum, then the tracked plan from it),
about 0.4 s each on a PC: minutes for the core box.  It prints its progress,
saves what it has every few seconds (``<hash>.partial.npz``) so that an
interrupted build resumes where it stopped, and writes the finished library
atomically (``<hash>.npz``).  The cache folder is ``SHEETSTEER_PLAN_CACHE``, else
``$XDG_CACHE_HOME/sheetsteer/onboard`` (``~/.cache/sheetsteer/onboard``).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from sheetsteer.files import atomic_path
from sheetsteer.planning import onboard_kernel as ok
from sheetsteer.scenario import NIP_MARGIN_MM, ConfigError, Scenario

#: plan intervals and table knots per interval of every node (plan()'s and Plan's defaults)
N_INTERVALS = 60
PER_INTERVAL = 10
#: rest to rest, the time budget the nodes are planned with [s] (the plans take 0.02-0.2 s)
REST_T_MAX_S = 1.0
#: the planner's sources: a change to any of them changes the plans (part of the hash)
PLANNER_SOURCES = ("cache.py", "optimal.py", "transcription.py", "guess.py", "casadi_model.py")


@dataclass(frozen=True)
class Box:
    """A grid of start poses, as offsets from the target: lows, highs and node counts.

    Attributes
    ----------
    dx_mm, dy_mm, dphi_deg : tuple of float
        (low, high) of x0 - x_target [mm], of the sheared lateral offset
        y0 - y_target + shear_mm_per_rad (phi0 - phi_target) [mm], and of
        phi0 - phi_target [deg].
    nodes : tuple of int
        Nodes per axis (>= 2 each; the box's edges are nodes).
    shear_mm_per_rad : float
        0: the second axis is the lateral offset itself.  On the fly,
        -x_target: the lateral offset of the sheet at the nips' line, about
        which the plans' durations fold (a start with the sheet already
        aligned at the nips only needs turning), so that the fold lies on a
        plane of nodes instead of across cells.
    """

    dx_mm: tuple[float, float]
    dy_mm: tuple[float, float]
    dphi_deg: tuple[float, float]
    nodes: tuple[int, int, int]
    shear_mm_per_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dx_mm", "dy_mm", "dphi_deg"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise ConfigError(f"Box.{name} must be a finite (low, high) with high > low, "
                                  f"got {(lo, hi)!r}")
        if len(self.nodes) != 3 or any(int(n) != n or n < 2 for n in self.nodes):
            raise ConfigError(f"Box.nodes must be three integers >= 2, got {self.nodes!r}")

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The node offsets along each axis [mm, mm, deg]."""
        return tuple(np.linspace(lo, hi, n) for (lo, hi), n in
                     zip((self.dx_mm, self.dy_mm, self.dphi_deg), self.nodes, strict=True))

    def contains(self, dx_mm: float, dy_mm: float, dphi_deg: float) -> bool:
        """Whether the start offsets (unsheared) lie in the box."""
        dys = dy_mm + self.shear_mm_per_rad * math.radians(dphi_deg)
        return (self.dx_mm[0] <= dx_mm <= self.dx_mm[1] and self.dy_mm[0] <= dys <= self.dy_mm[1]
                and self.dphi_deg[0] <= dphi_deg <= self.dphi_deg[1])

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.nodes))


#: the core box of the issue (|x0| <= 20 mm, |y0| <= 10 mm, |phi0| <= 5 deg), rest to rest
CORE_BOX = Box((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0), (9, 9, 9))
#: on the fly: timing +-0.5 mm, |phi0| <= 2 deg, and the lateral offset at the nips within
#: +-9.6 mm, which holds every y0 within +-5 mm at x_target = -130 mm (sheared: see Box).
#: 17 lateral nodes (1.2 mm apart): the plans' T follows about the square root of the
#: lateral offset from the fold, which a linear blend over 2.4 mm (9 nodes) overestimated
#: by up to 1.9 times near it (bench_onboard.py); 0.89 MB of tables
FLY_BOX = Box((-0.5, 0.5), (-9.6, 9.6), (-2.0, 2.0), (3, 17, 9))


def box_for(sc: Scenario) -> Box:
    """The library box of a scenario: :data:`FLY_BOX` on the fly (sheared about the nips'
    line, ``shear_mm_per_rad = -x_target_mm``), else :data:`CORE_BOX`."""
    if sc.reference.process_speed_mm_s > 0:
        return replace(FLY_BOX, shear_mm_per_rad=-sc.x_target_mm)
    return CORE_BOX


@functools.cache  # the sources of a running process do not change
def _planner_hash() -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in PLANNER_SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def fingerprint(sc: Scenario, box: Box) -> dict:
    """Everything a library's tables depend on (units in the names), as plain JSON values.

    The mechanism, the actuator limits (not their lags: the planner ignores
    them), the planner's limit fraction and skew bound, the target, the sheet,
    the process speed (and on the fly the time budget t_end_s), the grid, the
    box, the layout version and a hash of the planner's sources.  Nothing else
    (gains, switching, sensing) enters the tables.  The hash of all of them
    names the cache file; on the fly :meth:`Library.check` accepts a scenario
    that differs in the target's x (the frame) and the time budget, which the
    plans are invariant to (see there): a train builds one library, from its
    nominal sheet, and plans every sheet from it.
    """
    a, m, ref = sc.actuators, sc.mechanism, sc.reference
    fly = ref.process_speed_mm_s > 0
    return {
        "library_version": ok.LIBRARY_VERSION, "planner": _planner_hash(),
        "n_intervals": N_INTERVALS, "per_interval": PER_INTERVAL,
        "r_mm": m.r_mm, "b_mm": m.b_mm,
        "wheel_speed_limit_rad_s": a.wheel_speed_limit_rad_s,
        "wheel_accel_limit_rad_s2": a.wheel_accel_limit_rad_s2,
        "steer_limit_deg": a.steer_limit_deg, "steer_rate_limit_deg_s": a.steer_rate_limit_deg_s,
        "plan_limit_fraction": ref.plan_limit_fraction,
        "plan_skew_limit_deg": ref.plan_skew_limit_deg,
        "x_target_mm": sc.x_target_mm, "y_target_mm": sc.y_target_mm,
        "phi_target_deg": sc.phi_target_deg,
        "sheet_length_mm": sc.sheet_length_mm, "sheet_width_mm": sc.sheet_width_mm,
        "process_speed_mm_s": ref.process_speed_mm_s,
        "t_max_s": sc.t_end_s if fly else REST_T_MAX_S,
        "box": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(box).items()},
    }


def fingerprint_hash(fp: dict) -> str:
    """16 hex digits of SHA-256 over the fingerprint's canonical JSON."""
    return hashlib.sha256(json.dumps(fp, sort_keys=True).encode()).hexdigest()[:16]


def node_scenario(sc: Scenario, box: Box, dx_mm: float, dy_mm: float, dphi_deg: float) -> Scenario:
    """The scenario of one node: ``sc`` started at the target plus the offsets (``dy_mm``
    the box's sheared lateral offset)."""
    dy_mm = dy_mm - box.shear_mm_per_rad * math.radians(dphi_deg)
    over = {"x0_mm": sc.x_target_mm + dx_mm, "y0_mm": sc.y_target_mm + dy_mm,
            "phi0_deg": sc.phi_target_deg + dphi_deg, "reference": "optimal"}
    if sc.reference.process_speed_mm_s <= 0:
        over["t_end_s"] = REST_T_MAX_S
    return sc.with_params(**over)


def solve_node(sc: Scenario, box: Box, dx_mm: float, dy_mm: float, dphi_deg: float):
    """One node's record: (ok, T [s], normalized inputs (N, 4), message).

    The tracked plan of :func:`sheetsteer.planning.cache.plan_of`, its inputs normalized as
    :mod:`~sheetsteer.planning.onboard_kernel` describes; ok = False (and zeros)
    where the planner finds no maneuver.
    """
    from sheetsteer.planning.cache import plan_of
    from sheetsteer.planning.optimal import PlanInfeasible

    nsc = node_scenario(sc, box, dx_mm, dy_mm, dphi_deg)
    try:
        plan = plan_of(nsc, nsc.reference.plan_limit_fraction)
    except PlanInfeasible as exc:
        return False, 0.0, np.zeros((N_INTERVALS, 4)), str(exc)
    if plan.n_intervals == 0:  # the start is the target
        return True, 0.0, np.zeros((N_INTERVALS, 4)), "trivial"
    if plan.n_intervals != N_INTERVALS:  # pragma: no cover - plan_of's default grid
        raise RuntimeError(f"plan_of planned {plan.n_intervals} intervals, "
                           f"the library expects {N_INTERVALS}")
    u = plan.inputs.T.copy()
    u[:, :2] *= plan.T_s ** 2
    u[:, 2:] *= plan.T_s
    return True, float(plan.T_s), u, plan.status


def _solve_task(args):  # a worker process's unit of work (picklable)
    sc, box, idx, offsets = args
    return idx, solve_node(sc, box, *offsets)


def cache_dir() -> Path:
    """The library cache folder (module docstring)."""
    env = os.environ.get("SHEETSTEER_PLAN_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sheetsteer" / "onboard"


@dataclass(frozen=True)
class Library:
    """A built library: the packed array the kernel reads, and what it was built for."""

    packed: np.ndarray
    fingerprint: dict
    hash: str
    box: Box
    node_ok: np.ndarray  # (n0, n1, n2) bool
    node_T_s: np.ndarray  # (n0, n1, n2)

    @property
    def nbytes(self) -> int:
        """Size of the static table [bytes] (float64)."""
        return int(self.packed.nbytes)

    @property
    def on_the_fly(self) -> bool:
        """Whether the library plans on the fly (process speed > 0)."""
        return self.fingerprint["process_speed_mm_s"] > 0

    @property
    def x_reach_mm(self) -> float:
        """How far the box's first axis reaches from the target [mm], max(|low|, |high|):
        on the fly, the largest frame shift (:meth:`frame_shift_mm`) planned."""
        return max(abs(self.box.dx_mm[0]), abs(self.box.dx_mm[1]))

    def check(self, sc: Scenario) -> None:
        """Refuse a scenario the tables were not built for.

        Every entry of :func:`fingerprint` must match, except on the fly two that
        the tables do not depend on:

        * ``x_target_mm``, the frame.  On the fly the library's axes are offsets
          from the target on the schedule, and a scenario whose target lies s mm
          from the library's is planned in the library's frame: the kinematics are
          a rigid body's velocity field, so the library's problem is the sheet's for
          the material point s (cos, sin)(phi - phi_T) behind the reference point,
          whose plan is carried back to the reference point exactly
          (:func:`sheetsteer.nips.begin.plan_sheet`, done by
          :func:`sheetsteer.planning.onboard.plan_onboard`, by the sampled loops and
          the exported C at each sheet's begin).  The plan starts at the scenario's
          start and its inputs end the sheet on its own target.  This is what the
          exported C controller does for every sheet (its start carries the timing
          error x0 - x_target of the one exported target, and a sheet begun late
          a target moved on).  A shift of a train's target beyond the box's reach
          (:attr:`x_reach_mm`) is a fallback (``OUTSIDE_BOX``), not an error.
        * ``t_max_s``, the time budget ``t_end_s``.  On the fly the plans
          minimize the travel v T, i.e. their duration, under T <= budget, so a
          node's optimum does not depend on the budget it was solved under
          (the NLP's first guess does, its solution to the solver's tolerance);
          the budget only decides which nodes have a plan (none where the least
          T exceeds it).  A scenario with a shorter budget may therefore be
          given a plan that does not fit it: :func:`~sheetsteer.planning.onboard.plan_onboard`
          refuses a plan longer than the scenario's own ``t_end_s`` (status
          ``WINDOW``, the paper's reference instead).  With a longer budget the
          library's planless nodes stay planless (a ``NO_NODE_PLAN`` fallback
          where a plan might exist): conservative, never infeasible.

        Raises
        ------
        ConfigError
            Naming the first parameter that differs and both values.
        """
        fp = fingerprint(sc, self.box)
        free = ("x_target_mm", "t_max_s") if self.on_the_fly else ()
        for key, built in self.fingerprint.items():
            if key not in free and fp.get(key) != built:
                raise ConfigError(
                    f"the on-board plan library {self.hash} was built for {key} = {built!r}, "
                    f"the scenario has {fp.get(key)!r}: rebuild it for the new value")

    def frame_shift_mm(self, sc: Scenario) -> float:
        """s = the scenario's x_target_mm less the library's [mm] (0 rest to rest, where
        :meth:`check` requires the same target); see :meth:`check`."""
        return float(sc.x_target_mm - self.fingerprint["x_target_mm"]) if self.on_the_fly \
            else 0.0


def pack(sc: Scenario, box: Box, ok_mask: np.ndarray, T: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The kernel's flat library (layout in :mod:`~sheetsteer.planning.onboard_kernel`)."""
    a, m = sc.actuators, sc.mechanism
    frac = sc.reference.plan_limit_fraction
    stride = ok.NODE_HEAD + 4 * N_INTERVALS
    out = np.zeros(ok.LIB_HEADER + box.n_nodes * stride)
    F = ok.LibField
    out[F.VERSION], out[F.N], out[F.M] = ok.LIBRARY_VERSION, N_INTERVALS, PER_INTERVAL
    lows = (box.dx_mm[0], box.dy_mm[0], math.radians(box.dphi_deg[0]))
    spans = (box.dx_mm[1] - box.dx_mm[0], box.dy_mm[1] - box.dy_mm[0],
             math.radians(box.dphi_deg[1] - box.dphi_deg[0]))
    for i in range(3):
        out[F.N0 + i] = box.nodes[i]
        out[F.LO0 + i] = lows[i]
        out[F.STEP0 + i] = spans[i] / (box.nodes[i] - 1)
    out[F.X_TARGET], out[F.Y_TARGET] = sc.x_target_mm, sc.y_target_mm
    out[F.PHI_TARGET] = math.radians(sc.phi_target_deg)
    out[F.SPEED], out[F.R], out[F.B] = sc.reference.process_speed_mm_s, m.r_mm, m.b_mm
    full = (a.wheel_speed_limit_rad_s, a.wheel_accel_limit_rad_s2,
            math.radians(a.steer_limit_deg), math.radians(a.steer_rate_limit_deg_s))
    for i, v in enumerate(full):
        out[F.WHEEL_SPEED + i] = frac * v
        out[F.WHEEL_SPEED_MAX + i] = v
    out[F.HALF_LENGTH] = sc.sheet_length_mm / 2 - NIP_MARGIN_MM
    out[F.HALF_WIDTH] = sc.sheet_width_mm / 2 - NIP_MARGIN_MM
    out[F.SHEAR] = box.shear_mm_per_rad
    nodes = out[ok.LIB_HEADER:].reshape(box.n_nodes, stride)
    nodes[:, 0] = ok_mask.ravel()
    nodes[:, 1] = T.ravel()
    nodes[:, ok.NODE_HEAD:] = U.reshape(box.n_nodes, 4 * N_INTERVALS)
    return out


def _save(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def build(sc: Scenario, box: Box | None = None, *, folder: Path | None = None,
          workers: int = 1, progress: Callable[[str], None] | None = _stderr,
          save_every_s: float = 5.0) -> Library:
    """Build (or resume building) the library of ``sc`` over ``box``, and cache it.

    Parameters
    ----------
    sc : Scenario
        Any scenario of the family: its start pose is ignored, everything in
        :func:`fingerprint` is used.
    box : Box, optional
        Default :func:`box_for`.
    folder : Path, optional
        The cache folder; default :func:`cache_dir`.
    workers : int
        Processes solving nodes (1: this process).  Each builds its own NLP.
    progress : callable or None
        Called with one line of text per node solved (default: stderr).
    save_every_s : float
        How often the partial build is saved [s].

    Returns
    -------
    Library

    Raises
    ------
    ConfigError
        For a bad ``workers``.
    """
    box = box_for(sc) if box is None else box
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    folder = cache_dir() if folder is None else Path(folder)
    fp = fingerprint(sc, box)
    key = fingerprint_hash(fp)
    final, partial = folder / f"{key}.npz", folder / f"{key}.partial.npz"
    shape = box.nodes
    done = np.zeros(shape, bool)
    ok_mask = np.zeros(shape, bool)
    T = np.zeros(shape)
    U = np.zeros((*shape, N_INTERVALS, 4))
    if partial.exists():
        try:
            with np.load(partial) as z:
                if str(z["hash"]) == key:
                    done, ok_mask, T, U = (z["done"].copy(), z["ok"].copy(), z["T"].copy(),
                                           z["U"].copy())
        except (OSError, ValueError, KeyError):
            pass  # a broken partial file: start over
    axes = box.axes()
    todo = [(idx, (axes[0][idx[0]], axes[1][idx[1]], axes[2][idx[2]]))
            for idx in itertools.product(*(range(n) for n in shape)) if not done[idx]]
    n_all, t0, last_save = box.n_nodes, time.perf_counter(), time.perf_counter()
    if progress is not None and todo:
        progress(f"onboard library {key}: {len(todo)} of {n_all} nodes to solve "
                 f"({n_all - len(todo)} resumed) into {folder}")

    def record(idx, res, count):
        nonlocal last_save
        done[idx], ok_mask[idx], T[idx], U[idx] = True, res[0], res[1], res[2]
        if progress is not None:
            el = time.perf_counter() - t0
            eta = el / count * (len(todo) - count)
            off = tuple(float(a[i]) for a, i in zip(axes, idx, strict=True))
            progress(f"  node {n_all - len(todo) + count}/{n_all} "
                     f"({off[0]:+.2f} mm, {off[1]:+.2f} mm, {off[2]:+.2f} deg): "
                     + (f"T = {res[1]:.4f} s" if res[0] else f"no plan ({res[3][:60]})")
                     + f"  [{el:.0f} s, eta {eta:.0f} s]")
        if time.perf_counter() - last_save > save_every_s:
            _save(partial, hash=np.array(key), done=done, ok=ok_mask, T=T, U=U)
            last_save = time.perf_counter()

    try:
        if workers == 1:
            for count, (idx, off) in enumerate(todo, 1):
                record(idx, solve_node(sc, box, *off), count)
        elif todo:
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=workers) as pool:
                futs = [pool.submit(_solve_task, (sc, box, idx, off)) for idx, off in todo]
                for count, fut in enumerate(as_completed(futs), 1):
                    idx, res = fut.result()
                    record(idx, res, count)
    finally:
        if todo and not done.all():
            _save(partial, hash=np.array(key), done=done, ok=ok_mask, T=T, U=U)
    packed = pack(sc, box, ok_mask, T, U)
    _save(final, hash=np.array(key), fingerprint=np.array(json.dumps(fp, sort_keys=True)),
          packed=packed, ok=ok_mask, T=T)
    partial.unlink(missing_ok=True)
    lib = Library(packed, fp, key, box, ok_mask, T)
    _MEMORY[key] = lib
    return lib


_MEMORY: dict[str, Library] = {}


def load(sc: Scenario, box: Box | None = None, *, folder: Path | None = None,
         build_missing: bool = True, **build_kw) -> Library:
    """The library of ``sc`` (memory, then the cache folder, then :func:`build`).

    Raises
    ------
    ConfigError
        With ``build_missing = False`` when it is not cached; or a cached file that
        is broken or was built for other parameters (its fingerprint differs).
    """
    box = box_for(sc) if box is None else box
    fp = fingerprint(sc, box)
    key = fingerprint_hash(fp)
    hit = _MEMORY.get(key)
    if hit is not None:
        return hit
    path = (cache_dir() if folder is None else Path(folder)) / f"{key}.npz"
    if path.exists():
        try:
            with np.load(path) as z:
                stored = json.loads(str(z["fingerprint"]))
                lib = Library(z["packed"].copy(), stored, str(z["hash"]), box, z["ok"].copy(),
                              z["T"].copy())
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"the on-board plan library {path} is unreadable ({exc}): "
                              "delete it to rebuild") from None
        lib.check(sc)
        _MEMORY[key] = lib
        return lib
    if not build_missing:
        raise ConfigError(f"no on-board plan library for these parameters ({key}) in "
                          f"{path.parent}: build it (sheetsteer.planning.library.build)")
    return build(sc, box, folder=folder, **build_kw)
