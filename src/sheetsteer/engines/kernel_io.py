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
    #: from which the sampled loop begins the sheet at its first sample's view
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


def first_view(pb, period_s: float, n_samples: int) -> tuple[np.ndarray, bool]:
    """What the controller reads at a run's first sample (t = 0), made before the run from
    the same seeded draws the loops make it from, and whether the sheet begins there.

    Ideal sensing: the measurement (:class:`~sheetsteer.sensing.measurement.Sensors`, its
    noise and quantum).  Under edge sensing: the observer's estimate after its first
    sample (:class:`~sheetsteer.engines.sensing.EdgeObserver`); the sheet begins there
    unless it awaits the acquisition's hand-over
    (:func:`~sheetsteer.nips.begin.awaits_hand_over`: on the fly, not yet fixed); with
    either, not at a pose the scenario would refuse
    (:func:`~sheetsteer.nips.board.pose_plausible`).
    Returns (the view, N_STATE values; True if the sheet begins at the first sample).
    """
    from sheetsteer.model.state import S
    from sheetsteer.nips.begin import awaits_hand_over
    from sheetsteer.nips.board import pose_plausible

    sc = pb.scenario
    if sc.sensing.sensing != "edges":
        from sheetsteer.sensing.measurement import Sensors

        view, begins = Sensors(sc.sensors, period_s, n_samples).measure(0.0, pb.x0), True
    else:
        from sheetsteer.engines.sensing import EdgeObserver
        from sheetsteer.sensing.measurement import noise_draws

        ob = EdgeObserver(pb, period_s, n_samples, noise_draws(sc.sensors, n_samples))
        view = ob.step(0.0, pb.x0, np.zeros(4))
        begins = not awaits_hand_over(ob.run.arrays.acq, sc.reference.process_speed_mm_s)
    plausible = pose_plausible(view[S.X], view[S.Y], view[S.PHI], sc.mechanism.b_mm,
                               sc.sheet_length_mm, sc.sheet_width_mm) > 0.5
    return view, begins and plausible


def sheet_params(pb, period_s: float, n_samples: int) -> tuple[np.ndarray, dict]:
    """A sampled run's own packed parameters, and the summary entries that change with them.

    A copy of the problem's, except with ``reference = "onboard"``: there the sheet is
    planned, as the C library plans it at the sheet's begin, from the controller's view of
    its start (:func:`first_view`; the problem planned from the true start), by the same
    compiled kernel (:func:`sheetsteer.planning.onboard.plan_onboard`), and the summary's
    ``onboard_*`` entries are that plan's.  Where the sheet begins later than its first
    sample (on the fly under edge sensing, at the acquisition's hand-over) the view there
    is not known before the run, and the true start's plan stays (``onboard_view`` says
    which).
    """
    if pb.onboard is None:
        return pb.params.copy(), {}
    view, begins = first_view(pb, period_s, n_samples)
    if not begins:
        return pb.params.copy(), {"onboard_view": "true start"}
    from sheetsteer.model.state import S
    from sheetsteer.planning.onboard import plan_onboard
    from sheetsteer.problem import system_of

    sc = pb.scenario
    plan = plan_onboard(sc, pb.onboard.library,
                        start=(float(view[S.X]), float(view[S.Y]), float(view[S.PHI])))
    system = system_of(sc, table=plan.table) if plan.planned else system_of(sc)
    return system.packed.copy(), {**plan.summary(), "onboard_view": "first sample"}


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
           "first_view", "sheet_params",
           "Running", "Status", "StepControl", "edges_of", "jump_buffers", "row_buffers",
           "row_metrics", "run_spec"]
