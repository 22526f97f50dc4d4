"""What the compiled loops take and give back, as named structures.

Both compiled loops, the continuous engine's (:mod:`sheetsteer.engines._fast_kernel`) and
the sampled-data loop's (:mod:`sheetsteer.engines._compiled_loop_kernel`), take their
arguments as the :class:`typing.NamedTuple` classes below and return a :class:`KernelOut`.
numba compiles a named tuple to a struct, so a field is read at a fixed offset, as a
positional argument was; its readers, compiled or not, use names only.  Each structure
is built in one place: the inputs by the functions at the bottom, called by the two
engine modules, the outputs by the kernels.

Units are the library's internal ones (mm, rad, s).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from sheetsteer.hybrid import TerminationCause
from sheetsteer.jit import jitable
from sheetsteer.model.state import N_STATE


class Status(IntEnum):
    """How a compiled run ended: the code a kernel returns, named as the
    :class:`~sheetsteer.hybrid.TerminationCause` it stands for (:attr:`cause`).

    ``END_OF_TIME`` is also the code of a run still going.
    """

    END_OF_TIME = 0
    MAX_JUMPS = 1
    ZENO = 2
    NAN_STATE = 3
    LEFT_DOMAIN = 4
    SOLVER_FAILURE = 5
    FLOW_ERROR = 6

    @property
    def cause(self) -> TerminationCause:
        """The termination cause of the same name."""
        return TerminationCause[self.name]


if [s.name for s in Status] != [c.name for c in TerminationCause]:
    raise ImportError("hybrid.TerminationCause changed: update engines.kernel_io.Status")


# --- inputs ---------------------------------------------------------------------------
class RunSpec(NamedTuple):
    """The run itself, for both loops."""

    x0: np.ndarray  #: initial plant state (N_STATE,)
    mode0: int  #: initial mode, its index in :data:`sheetsteer.nips.compiled.MODES`
    t_end: float  #: end time [s] (a run starts at t = 0)
    p: np.ndarray  #: the packed parameter vector every flow, guard and law reads (the run's
    #: own copy: the sampled loop writes the sheet's reference into it, :attr:`rp`)
    spec: np.ndarray  #: the packed spec (:func:`sheetsteer.nips.spec.pack_spec`)
    #: the reference's shape (:meth:`~sheetsteer.control.references.ReferenceParams.packed`),
    #: from which the sampled loop begins the sheet at its view then
    #: (:func:`sheetsteer.nips.begin.begin_sheet`); the continuous loop does not read it
    rp: np.ndarray
    #: the board parameters (:func:`sheetsteer.nips.board.board_defaults`): what the
    #: controller's wait before the sheet begins screens its view with
    bp: np.ndarray


class Edges(NamedTuple):
    """The automaton's edges as parallel arrays, in edge order
    (:class:`sheetsteer.nips.compiled.EdgeTable`)."""

    source: np.ndarray  #: int64, mode index
    target: np.ndarray  #: int64, mode index
    guard: np.ndarray  #: int64, guard index
    reset: np.ndarray  #: int64, reset index (the continuous loop only)
    priority: np.ndarray  #: int64, lower wins
    min_dwell: np.ndarray  #: float64 [s]


class StepControl(NamedTuple):
    """The continuous loop's integrator: tolerances, steps, the sample grid, and scipy's
    Dormand-Prince 5(4) tableau (``RK45.A`` padded to 6 x 6, ``B``, ``C``, ``E``, ``P``)."""

    rtol: float
    atol: float
    max_steps: np.ndarray  #: largest step per mode index [s]
    sample_dt: float  #: the row grid [s]
    exact_tail: bool  #: a final mode's rest by its linearization's exact solution
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    P: np.ndarray


class EventConstants(NamedTuple):
    """How the continuous loop watches and locates guards
    (:class:`sheetsteer.hybrid.EventOptions`), and when it stops jumping."""

    max_jumps: int
    zeno_max: int  #: more than this many jumps ...
    zeno_window: float  #: ... within this time [s] is Zeno behaviour
    n_sub: int  #: interior guard points per step
    xtol: float  #: root-finder tolerance [s]
    gtol: float  #: the guard band at a segment start


class LoopControl(NamedTuple):
    """The sampled-data loop's clock and its controller's limits."""

    period: float  #: the control period [s]
    n_ticks: int  #: control periods (samples 0 .. n_ticks)
    n_sub: int  #: RK4 steps per period
    max_chain: int  #: most edges in one sample before Zeno behaviour
    max_jumps: int


class LoopHardware(NamedTuple):
    """The sampled-data loop's actuators, sensors and contact, packed by their modules."""

    actuators: np.ndarray  #: :func:`sheetsteer.model.actuators.pack_actuators`
    sensors: np.ndarray  #: :func:`sheetsteer.sensing.measurement.pack_sensors`
    contact: np.ndarray  #: :func:`sheetsteer.model.compliance.pack_contact`
    compliant: bool  #: the compliant plant (else the rigid one)
    edge_sensing: bool  #: the controller reads the observer's estimate (``sensing = "edges"``)


class RowBuffers(NamedTuple):
    """Where a loop writes its rows (t, j, mode index, state); with ``record`` False
    (a sweep's run) nothing is written and one row of each suffices."""

    record: bool
    t: np.ndarray
    j: np.ndarray
    mode: np.ndarray
    x: np.ndarray


class JumpBuffers(NamedTuple):
    """Where a loop writes its jumps: time, edge index, state before and after the reset
    (the sampled loop resets nothing: one array serves as both)."""

    t: np.ndarray
    edge: np.ndarray
    x_minus: np.ndarray
    x_plus: np.ndarray


# --- the loops' running metrics --------------------------------------------------------
class Running(IntEnum):
    """The slots of a loop's running row metrics (a float array): what it folds its rows
    into as it goes (the continuous loop uses the first five)."""

    N_ROWS = 0  #: rows so far
    T_CONVERGED = 1  #: the time from which every row so far is within spec [s]
    PENDING_BAD = 2  #: 1.0 while the last row was out of spec
    MAX_STEER = 3  #: the largest |steering| so far [rad]
    MAX_DELTA = 4  #: the largest |constraint error| so far [mm/s]
    T_REGISTERED = 5  #: the time from which lateral and skew are within spec [s]
    PENDING_UNREGISTERED = 6  #: 1.0 while the last row was not registered
    SPAN_T = 7  #: the current hybrid-time interval: its first row's time [s],
    SPAN_J = 8  #: its jump count,
    SPAN_MODE = 9  #: its mode index,
    LAST_T = 10  #: and the time of the last row [s]
    TIME_Q1 = 11  #: hybrid time spent in each mode, closed intervals [s]
    TIME_Q2 = 12
    TIME_Q3 = 13
    TIME_Q4 = 14
    TIME_Q5 = 15  #: (q5, the hold, is a sampled-data mode only)


#: the length of a running-metrics array
N_RUNNING = len(Running)


# --- outputs --------------------------------------------------------------------------
class RowMetrics(NamedTuple):
    """What either loop folds its rows into as it goes: the figures of a sweep's row."""

    t_converged: float  #: the first row time from which every row is within spec; -1: none
    max_abs_steer_rad: float
    max_abs_delta: float  #: the largest |constraint error| of a row [mm/s]
    time_q1: float  #: hybrid time spent in each mode [s]
    time_q2: float
    time_q3: float
    time_q4: float
    time_q5: float  #: the hold (the sampled-data loops only; 0 in the continuous one)
    n_rows: int
    n_jumps: int
    status: Status


class FastCounts(NamedTuple):
    """The continuous loop's own counters."""

    n_steps: int  #: accepted steps
    n_rhs: int  #: right-hand sides evaluated
    n_steps_q1: int
    n_steps_q2: int
    n_steps_q3: int
    n_steps_q4: int
    n_rejected: int
    n_tail_tries: int  #: exact-tail tests
    t_exact_tail: float  #: where the exact tail took over [s]; -1: nowhere
    n_tail_rows: int  #: rows the exact tail evaluated


class LoopFigures(NamedTuple):
    """The sampled-data loop's own figures."""

    singular_samples: int  #: samples that held the last command
    sat_steer1: float  #: time each actuator's limits held it back [s]
    sat_steer2: float
    sat_wheel1: float
    sat_wheel2: float
    slip_nip1: float  #: slip distance at each nip [mm]
    slip_nip2: float
    max_slip_speed: float  #: [mm/s]
    t_registered: float  #: from then on lateral and skew within spec [s]; -1: never
    balance_ratio: float  #: the worst net force of the force balance, of its scale
    t_fail: float  #: where a period failed [s] (NaN if none did)
    zeno_edge: int  #: the edge index that ended a Zeno chain (-1: none)


@jitable
def row_metrics(state, time_in, n_jumps, status):
    """The run's :class:`RowMetrics` from the running ``state`` (``time_in``: hybrid
    time per mode index, four or five of them) and its jumps and :class:`Status`."""
    t_conv = state[Running.T_CONVERGED] if state[Running.PENDING_BAD] < 0.5 else -1.0
    t_q5 = time_in[4] if time_in.shape[0] > 4 else 0.0
    return RowMetrics(t_conv, state[Running.MAX_STEER], state[Running.MAX_DELTA], time_in[0],
                      time_in[1], time_in[2], time_in[3], t_q5, int(state[Running.N_ROWS]),
                      n_jumps, status)


class KernelOut(NamedTuple):
    """What a compiled loop returns."""

    x_end: np.ndarray  #: the state at ``t_end``
    mode_end: int
    t_end: float  #: the time of the last row [s]
    rows: RowMetrics
    own: tuple  #: :class:`FastCounts` or :class:`LoopFigures`


# --- building the inputs: the one place each is made -------------------------------------
def run_spec(pb, p: np.ndarray | None = None) -> RunSpec:
    """A :class:`~sheetsteer.problem.Problem`'s run, with ``p`` as its packed parameters
    (default a copy of the problem's: the run writes them, the problem's own are left as
    they are; :func:`sheet_params` gives a run's)."""
    from sheetsteer.nips.board import board_defaults
    from sheetsteer.nips.compiled import mode_index

    return RunSpec(pb.x0, mode_index(pb.mode0), pb.scenario.t_end_s,
                   pb.params.copy() if p is None else p,
                   pb.spec, np.array(pb.scenario.reference.packed()),
                   board_defaults(pb.scenario))


class SheetPlan(NamedTuple):
    """What a sampled loop plans a sheet with at its begin (``reference = "onboard"``:
    :func:`sheetsteer.nips.begin.plan_at_begin`, as the C library plans it); built by
    :func:`sheet_params`."""

    on: bool  #: plan at the begin (False: not on board, or no plan possible for the scenario)
    lib: np.ndarray  #: the packed plan library (:mod:`sheetsteer.planning.onboard_kernel`)
    fixed: np.ndarray  #: a planned packing's block before the table (REF_TABLE entries)
    budget: float  #: the longest plan from the sheet's first sample [s] (inf rest to rest)
    U: np.ndarray  #: the planner's work arrays
    jac: np.ndarray
    table: np.ndarray  #: receives the plan's table
    #: the plan's record (:data:`sheetsteer.nips.begin.N_PLAN_OUT`: status, T, worst,
    #: shots, the begin's elapsed time); status NaN until the sheet has begun
    out: np.ndarray


def sheet_params(pb) -> tuple[np.ndarray, SheetPlan]:
    """A sampled run's own packed parameters and what it plans its sheet with.

    A copy of the problem's, except with ``reference = "onboard"``: there the sheet is
    planned inside the loop at its begin, as the C library plans it, from the controller's
    view then (its first sample's, or on the fly under edge sensing the estimate at the
    acquisition's hand-over), by the same kernel
    (:func:`sheetsteer.nips.begin.plan_at_begin`: on the fly in the library's frame, as
    :func:`~sheetsteer.planning.onboard.plan_onboard` plans); the run starts from
    the paper's packing (the problem planned from the true start), with room for the
    largest table, and :func:`plan_summary` gives the plan's summary entries after the run.
    Without it the plan is off (and its arrays are placeholders).
    """
    from sheetsteer.nips.automaton import REF_TABLE
    from sheetsteer.nips.begin import N_PLAN_OUT

    out = np.full(N_PLAN_OUT, np.nan)
    if pb.onboard is None:
        z = np.zeros(1)
        return pb.params.copy(), SheetPlan(False, np.zeros(64), np.zeros(REF_TABLE), math.inf,
                                           z, np.zeros(9), np.zeros(64), out)
    from sheetsteer.control import plan_reference as tab
    from sheetsteer.planning import library as libmod
    from sheetsteer.planning.onboard_kernel import OnboardStatus, table_size
    from sheetsteer.problem import system_of

    sc = pb.scenario
    lib = pb.onboard.library if pb.onboard.library is not None else libmod.load(sc)
    n_table = table_size(libmod.N_INTERVALS, libmod.PER_INTERVAL)
    paper = system_of(sc).packed
    p = np.zeros(REF_TABLE + n_table)
    p[:paper.size] = paper
    trivial = np.zeros(tab.HEADER + tab.N_COLS)  # any table: the block before it is wanted
    trivial[0] = 1.0
    fixed = system_of(sc, table=trivial).packed[:REF_TABLE].copy()
    on = abs(lib.frame_shift_mm(sc)) <= lib.x_reach_mm  # plan_onboard's reach
    if not on:  # a train's sheet too far from the library's frame: OUTSIDE_BOX
        out[:4] = (float(OnboardStatus.OUTSIDE_BOX), 0.0, 0.0, 0.0)
    budget = sc.t_end_s if lib.on_the_fly else math.inf
    return p, SheetPlan(on, np.ascontiguousarray(lib.packed, dtype=float), fixed, budget,
                        np.zeros(4 * libmod.N_INTERVALS), np.zeros(9), np.zeros(n_table), out)


def plan_summary(pb, plan: SheetPlan, edge_sensing: bool) -> dict:
    """The summary's ``onboard_*`` entries of a run's plan (:func:`sheet_params`; none
    without ``reference = "onboard"``), as
    :meth:`~sheetsteer.planning.onboard.OnboardResult.summary` gives them, but
    ``onboard_compute_s`` None (planned inside the loop, not timed:
    ``benchmarks/bench_onboard.py`` times the planner) and ``onboard_view``: whose view
    the plan was made from ("first sample", "hand-over" (of the acquisition, on the fly
    under edge sensing) or "first plausible sample"; "none": the sheet never began),
    ``onboard_t_begin_s`` its time [s]."""
    if pb.onboard is None:
        return {}
    from sheetsteer.nips.begin import PLAN_BEGIN, PLAN_SHOTS, PLAN_STATUS, PLAN_T, PLAN_WORST
    from sheetsteer.planning.onboard_kernel import OnboardStatus

    o = plan.out
    lib_hash = pb.onboard.library_hash
    if math.isnan(o[PLAN_BEGIN]):
        return {"onboard_view": "none"}
    status = OnboardStatus(int(o[PLAN_STATUS]))
    planned = status is OnboardStatus.PLANNED
    begin = float(o[PLAN_BEGIN])
    if begin == 0.0:
        view = "first sample"
    else:
        view = "hand-over" if edge_sensing else "first plausible sample"
    return {"onboard_status": status.name.lower(), "onboard_fallback": not planned,
            "onboard_T_s": float(o[PLAN_T]) if planned else None,
            "onboard_worst_limit_ratio": float(o[PLAN_WORST]),
            "onboard_shots": int(o[PLAN_SHOTS]),
            "onboard_compute_s": None, "onboard_library": lib_hash,
            "onboard_view": view, "onboard_t_begin_s": begin}


def edges_of(table) -> Edges:
    """An :class:`~sheetsteer.nips.compiled.EdgeTable` as the loops read it."""
    return Edges(table.source, table.target, table.guard, table.reset, table.priority,
                 table.min_dwell_s)


def row_buffers(n_rows: int, record: bool) -> RowBuffers:
    """Room for ``n_rows`` rows (one without ``record``)."""
    n = n_rows if record else 1
    return RowBuffers(record, np.empty(n), np.empty(n, np.int64), np.empty(n, np.int64),
                      np.empty((n, N_STATE)))


def jump_buffers(n_jumps: int, resets: bool) -> JumpBuffers:
    """Room for ``n_jumps`` jumps; ``resets`` False: one state array for both sides."""
    x_minus = np.empty((n_jumps, N_STATE))
    return JumpBuffers(np.empty(n_jumps), np.empty(n_jumps, np.int64), x_minus,
                       np.empty((n_jumps, N_STATE)) if resets else x_minus)


__all__ = ["Edges", "EventConstants", "FastCounts", "JumpBuffers", "KernelOut", "LoopControl",
           "LoopFigures", "LoopHardware", "N_RUNNING", "RowBuffers", "RowMetrics", "RunSpec",
           "SheetPlan", "plan_summary", "sheet_params",
           "Running", "Status", "StepControl", "edges_of", "jump_buffers", "row_buffers",
           "row_metrics", "run_spec"]
