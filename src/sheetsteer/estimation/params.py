"""The observer's parameters, their packing for the kernels, and the kernels' arrays.

:class:`ObserverParams` is what a scenario sets (``sensing = "edges"``); the kernels
never read it.  :func:`pack_observer` turns it, once per run, into a
:class:`PackedObserver`: a ``typing.NamedTuple`` of floats in the kernels' units
(mm, rad, s), which numba compiles to a struct read at static offsets and a C
translator can turn into a ``struct`` of ``double``.  :class:`ObserverArrays` holds the
arrays one observer runs on (its estimate, covariance, memory and work space), each of
a fixed shape; :func:`observer_arrays` allocates them.

Every other module of :mod:`sheetsteer.estimation` reads these; this module reads only
the layouts of their state blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import NamedTuple

import numpy as np

from sheetsteer.estimation.acquisition import ACQ_CAPACITY, N_ACQ, N_BUF_COLS
from sheetsteer.estimation.edge_faults import FM_BASE, N_FM
from sheetsteer.model import compliance
from sheetsteer.model.ranges import check_fields
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import EdgeReadings, new_readings
from sheetsteer.sensing.encoders import (
    COUNTS,
    EDGE_TIMING,
    ENCODER_SPEEDS,
    N_ENC,
    N_HIST_COLS,
    timing_timeout_samples,
    window_samples,
)

#: the observer kinds of ``sensing = "edges"`` (``observer``), in their packed codes' order
OBSERVER_KINDS = ("ekf", "luenberger")
EKF, LUENBERGER = 0, 1


@dataclass(frozen=True)
class ObserverParams:
    """The observer of ``sensing = "edges"`` and its tuning.

    Parameters
    ----------
    observer : {"ekf", "luenberger"}
        The observer's kind: the extended Kalman filter (default;
        :mod:`sheetsteer.estimation.ekf`), or the extended Luenberger observer
        (:mod:`sheetsteer.estimation.luenberger`: the same prediction, corrections with
        gains placed by ``luen_*``).  The other ``obs_*`` parameters serve both: the
        noise model (the Luenberger observer's sigma), the acquisition, the gate.
    obs_accel_sigma_rad_s2 : float
        White-noise density of the wheel acceleration the filter does not know
        [rad/s^2 per sqrt(Hz)]; 1.  The actuators deliver the clamped command (the
        filter's prediction) up to their lags and the stops, so the filter may trust
        it; a speed reading W/2 late tells theta_dot(t) only to within
        sqrt(q_a W / 3) (0.8 rad/s at 20, 0.18 at 1 for a 5 ms window), so it must.
        ``benchmarks/bench_sensing.py --accel-sigma`` compares values.
    obs_steer_rate_sigma_deg_s : float
        The same for the steering rate [deg/s per sqrt(Hz)]; 2.
    obs_pose_sigma_mm_s : float
        White-noise density of the sheet's velocity off the rigid kinematics
        [mm/s per sqrt(Hz)] (slip, creep); 0.03.  It sets how fast the filter
        forgets: under one side sensor the skew shows only as the reading drifts
        with x, and a y that may wander by sigma sqrt(t) hides that drift, so a
        smaller value observes the skew sooner; the compliant plant's creep is mostly
        a steady bias the edge readings remove.
    obs_phi_sigma_deg_s : float
        The same for the skew rate [deg/s per sqrt(Hz)]; 0.005.
    obs_p0_pos_mm, obs_p0_phi_deg : float
        Initial 1-sigma uncertainty of (x, y) [mm] and phi [deg] about the
        nominal pose (the target); 20 and 5, the core box.
    obs_p0_speed_rad_s : float
        Initial 1-sigma of the wheel speeds [rad/s]; 0.1 (the machine knows
        whether the sheet arrives at rest or at process speed).
    obs_gate_sigma : float
        Innovation gate [standard deviations]: an edge reading further than this
        from its prediction is rejected; 6 (a false rejection every 5e8 readings
        of a consistent filter).  0 disables the gate.
    obs_acquire_iterations : int
        Gauss-Newton iterations per sample of the acquisition's batch solve
        (:mod:`sheetsteer.estimation.acquisition`), warm-started from the last
        sample's solution; 4 (from 20 mm, 10 mm and 5 deg off, three readings
        reach the solution in 3; later samples move it by micrometres).
    obs_acquire_handover_mm, obs_acquire_handover_deg : float
        The acquisition hands the pose to the filter once the batch's 1-sigma of
        x and y is at most the first [mm] and that of phi at most the second
        [deg]: the information matrix then fixes all three (the largest diagonal
        entry of N^-1 bounds its largest eigenvalue within a factor 3); 0.01 and
        0.01.  At 3 sigma of phi (5.2e-4 rad) the edge model's curvature
        (W/2 phi^2 / 2) is 0.014 um, 1/300 of one reading's 4 um noise, so the
        filter's linearization is exact from there on; three sensors in view meet
        it at the first sample.
    obs_acquire_bin_mm : float
        Readings of one sensor taken within this much odometry travel of each
        other are merged into one entry of the batch [mm]; 0.25 (over a 10 mm
        acquisition the skew information lost is (0.25/10)^2, 0.06 %; at rest
        the buffer does not grow).
    obs_reacquire_samples : int
        Readings in a row of one sensor that the gate rejects before the
        filter starts over: a new acquisition from the current estimate with the
        pose prior P0 (x's own variance while the lead edge is unseen); 10 (5 ms
        at 2 kHz).  A filter that has locked
        onto a wrong pose rejects every true reading and never recovers without it.
    obs_creep_sigma_mm_s2 : float
        Compliant plant only: white-noise density of the rate of the filter's creep
        states [mm/s^2 per sqrt(Hz)] (its skew part: this over the nip spacing b); 0.2.
        The filter predicts the creep with the plant's contact model
        (:func:`~sheetsteer.estimation.ekf.model_creep`: the drag's steady
        -D / (2 c_long) = -0.1 mm/s along the motion, and the nips' lateral creep while
        they steer); the states carry what that model leaves out (its parameters' error,
        a nip losing grip), and this density keeps them able to follow a change the
        model lacks.
    obs_p0_creep_mm_s : float
        Initial 1-sigma of the creep states [mm/s] (compliant plant): the creep
        model's error; 0.05, the steady creep's share of a drag known to +-50 %.
        Along x it is observed only while the lead edge is in view (about 60 ms on
        the fly at 500 mm/s), so the prior sets how far x is dead-reckoned off after.
    obs_drag_ratio : float
        The drag the filter's creep model assumes, as a multiple of the plant's
        ``drag_n`` (compliant plant); 1: the model is the plant's.  An experiment on
        the model's error: 2 or 2/3 give the model 0.2 N against a plant's 0.1 or 0.3 N.
    obs_raw_speed : bool
        The controller reads the encoders' last speed reading itself in place of
        the filter's wheel speeds (``encoder_speed`` ``window`` or ``edge_timing``
        only); False.  An experiment, to show what the filter buys: the filter
        runs on as before, only the controller's view changes.
    luen_pose_rad_s : float
        ``observer = "luenberger"``: the rate [1/s] at which an edge-observed
        coordinate of the pose error decays (its eigenvalue exp(-w D) per reading
        covering D s of scans); 200: 5 ms, and one scan's 5.8 um of noise (5 um and
        the 10 um pitch) leaves sqrt(w / (2 line rate)) of it, 0.82 um, in each
        reading's coordinate, and 0.58 um in y, the two side sensors' mean.
    luen_skew_length_mm : float
        The length that weighs a skew against a position in the edge gains [mm]
        (W = diag(1, 1, 1/l^2)); 100, half the side sensors' baseline.
    luen_wheel_rad_s : float
        The wheel observer's double eigenvalue [1/s] (counts; speed readings: the
        speed's single one); 1000: half the control rate, faster than the 2000/s
        wheel servo's error settles (exp(-1000 t): 0.5 ms to 1/e).
    luen_steer_rad_s : float
        The steering encoders' eigenvalue [1/s]; 500.
    luen_creep_rad_s : float
        Compliant plant: the creep twist's eigenvalue along each edge-observed
        coordinate [1/s] (the pose's is ``luen_pose_rad_s``); 10, slower than the pose's:
        the creep's estimate differentiates the readings' noise.
    obs_fault_isolation : bool
        Test every edge sensor against the odometry over time and isolate one that
        fails (:mod:`sheetsteer.estimation.edge_faults`: a stuck or biased sensor, which
        three sensors for three coordinates cannot reveal at one sample); True.
    obs_fault_alarm : float
        False-alarm probability of one differential test (chi-square, one degree of
        freedom) [1]; 1e-9: its threshold is 37.3 (6.1 sigma), and at 2000 tests per
        second of 3 sensors at most one false isolation per 1.7e5 s of running.
    obs_fault_suspect : float
        The same, for the sensor whose readings the gate has rejected
        ``obs_reacquire_samples`` times in a row (tested in place of starting a
        re-acquisition) [1]; 1e-3 (3.3 sigma): the gate's rejections are evidence
        already, the test only tells the sensor's fault from the filter's.
    obs_fault_window_s : float
        The longest time over which a sensor's reading is compared with the odometry
        [s]; 0.05: the odometry's drift sqrt(q_pos dt), 6.7 um at the default
        ``obs_pose_sigma_mm_s``, stays about one reading's noise, and a stuck sensor
        is found once its edge has moved by about 50 um (6.1 sigma) within it.
    obs_fault_rejoin_s : float
        An isolated sensor takes part again after its readings have passed the
        differential test and the gate for this long in a row [s]; 0.2.
    obs_fault_creep_mm_s : float
        Compliant plant: the 1-sigma of the creep velocity that the fault monitor's
        odometry leaves out [mm/s] (its skew part: this over the nip spacing b): it moves
        by the rigid kinematics and the modelled creep, not by the creep states, which a
        stuck sensor drags; 0.1, the default contact's whole steady creep
        drag / (2 c_long) (conservative: the states' prior, ``obs_p0_creep_mm_s``, says
        the model is within 0.05).  It sets the compliant plant's detection limit:
        an edge moving faster than about 6 sigma of it, 0.6 mm/s plus the skew's share.
    """

    obs_accel_sigma_rad_s2: float = 1.0
    obs_steer_rate_sigma_deg_s: float = 2.0
    obs_pose_sigma_mm_s: float = 0.03
    obs_phi_sigma_deg_s: float = 0.005
    obs_p0_pos_mm: float = 20.0
    obs_p0_phi_deg: float = 5.0
    obs_p0_speed_rad_s: float = 0.1
    obs_gate_sigma: float = 6.0
    obs_acquire_iterations: int = 4
    obs_reacquire_samples: int = 10
    obs_creep_sigma_mm_s2: float = 0.2
    obs_p0_creep_mm_s: float = 0.05
    obs_drag_ratio: float = 1.0
    obs_raw_speed: bool = False
    obs_acquire_handover_mm: float = 0.01
    obs_acquire_handover_deg: float = 0.01
    obs_acquire_bin_mm: float = 0.25
    observer: str = "ekf"
    luen_pose_rad_s: float = 200.0
    luen_skew_length_mm: float = 100.0
    luen_wheel_rad_s: float = 1000.0
    luen_steer_rad_s: float = 500.0
    luen_creep_rad_s: float = 10.0
    obs_fault_isolation: bool = True
    obs_fault_alarm: float = 1e-9
    obs_fault_suspect: float = 1e-3
    obs_fault_window_s: float = 0.05
    obs_fault_rejoin_s: float = 0.2
    obs_fault_creep_mm_s: float = 0.1

    def __post_init__(self) -> None:
        if self.observer not in OBSERVER_KINDS:
            raise ValueError(f"observer must be one of {OBSERVER_KINDS}, got {self.observer!r}")
        for name in ("obs_raw_speed", "obs_fault_isolation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        check_fields(self)


class PackedObserver(NamedTuple):
    """What the observer kernels read (mm, rad, s), packed once by :func:`pack_observer`.

    Every field is a float (codes and counts too), so that the struct is homogeneous.
    Fields a run does not use stay 0 (the speed modes' without them, the creep model's
    on the rigid plant).
    """

    # the noise model: random-walk densities and reading variances
    q_pos: float = 0.0  # the pose's position random walk [mm^2/s]
    q_phi: float = 0.0  # its skew's [rad^2/s]
    q_acc: float = 0.0  # the wheel acceleration's [rad^2/s^3]
    q_steer: float = 0.0  # the steering rate's [rad^2/s]
    r_theta: float = 0.0  # a wheel count's variance q^2 / 12 [rad^2]
    q_theta: float = 0.0  # one count's angle [rad]
    r_steer: float = 0.0  # a steering encoder reading's variance [rad^2]
    q_steer_enc: float = 0.0  # the steering encoders' resolution [rad]
    s_steer: float = 0.0  # their noise [rad] (0 without noise)
    r_edge_scan: float = 0.0  # one edge scan's variance [mm^2]
    gate: float = 0.0  # the innovation gate [sigma] (0: none)
    # the acquisition and the re-acquisition
    iterations: float = 0.0  # Gauss-Newton iterations per sample
    r: float = 0.0  # wheel radius [mm]
    b: float = 0.0  # half the nip spacing [mm]
    p0_pos: float = 0.0  # the pose prior's position variance [mm^2]
    p0_phi: float = 0.0  # and its skew's [rad^2]
    reacquire: float = 0.0  # rejections in a row that start a re-acquisition
    handover_pos: float = 0.0  # the hand-over's position sigma [mm]
    handover_phi: float = 0.0  # and skew sigma [rad]
    bin: float = 0.0  # the batch's bin [mm]
    # the wheel encoders' interface
    enc_mode: float = 0.0  # the index of ``encoder_speed`` in ENCODER_SPEEDS
    window_n: float = 0.0  # the speed window (edge timing: the timeout) in control periods
    period: float = 0.0  # the control period [s] (0: not given)
    timer_hz: float = 0.0  # the capture timer's clock [Hz]
    raw_speed: float = 0.0  # 1: the controller reads the raw speed readings
    # the creep states (compliant plant)
    q_creep: float = 0.0  # their random walk [mm^2/s^3]
    q_creep_phi: float = 0.0  # their skew part's [rad^2/s^3]
    # the observer's kind and the Luenberger gains
    kind: float = 0.0  # EKF or LUENBERGER
    l_pose: float = 0.0  # luen_pose_rad_s [1/s]
    l_wheel: float = 0.0  # luen_wheel_rad_s [1/s]
    l_steer: float = 0.0  # luen_steer_rad_s [1/s]
    l_skew: float = 0.0  # luen_skew_length_mm [mm]
    l_creep: float = 0.0  # luen_creep_rad_s [1/s]
    # the filter's contact model (compliant plant; c_long 0: none)
    c_long: float = 0.0
    c_lat: float = 0.0
    c_lim: float = 0.0
    drag: float = 0.0
    rot: float = 0.0
    # the edge fault monitor
    f_on: float = 0.0  # 1: isolation on
    f_alarm: float = 0.0  # the chi-square threshold of one test
    f_suspect: float = 0.0  # the threshold of a suspected sensor's test
    f_window: float = 0.0  # the test's longest span [s]
    f_rejoin: float = 0.0  # the time an isolated sensor must pass [s]
    f_creep: float = 0.0  # the creep the odometry leaves out, squared [mm^2/s^2]


#: the filter's extra states on the compliant plant: the creep twist (x_dot, y_dot
#: [mm/s], phi_dot [rad/s]) the sheet moves with on top of the rigid kinematics and the
#: modelled creep (:func:`~sheetsteer.estimation.ekf.model_creep`): what the contact
#: model leaves out
C_X, C_Y, C_PHI = N_STATE, N_STATE + 1, N_STATE + 2
N_CREEP = 3
#: the observer's counters (``stats``): edge readings used, rejected, the sum of their NIS,
#: re-acquisitions, and from REJECT_RUN per sensor the readings in a row the gate rejected;
#: then the sensor fault monitor's block (:mod:`sheetsteer.estimation.edge_faults`, from
#: ``FM_BASE`` = REJECT_RUN + N_EDGE)
N_USED, N_REJECTED, NIS_SUM, N_REACQUIRED, REJECT_RUN = 0, 1, 2, 3, 4
N_STATS = FM_BASE + N_FM
#: the acquisition's work space: a vector and a matrix of this size
N_WORK = 9


def chi2_1_quantile(alpha: float) -> float:
    """The threshold that a chi-square variable of one degree of freedom exceeds with
    probability ``alpha``: the square of the normal's two-sided quantile."""
    return NormalDist().inv_cdf(1.0 - 0.5 * alpha) ** 2


def work_rows(nf: int) -> int:
    """Rows of the work block ``w`` of :func:`~sheetsteer.estimation.ekf.ekf_predict` for a
    filter of size nf: its RK4 stages, A and F P (which the corrections reuse as work
    space), and a last row that holds the modelled creep e of the period
    (:func:`~sheetsteer.estimation.ekf.held_creep`)."""
    return 7 + 2 * nf


def filter_size(compliant: bool) -> int:
    """The filter's state length: the plant state, and the creep twist when compliant."""
    return N_STATE + (N_CREEP if compliant else 0)


def pack_observer(op: ObserverParams, sensors, sensing, r_mm: float, b_mm: float,
                  noise: bool, period_s: float | None = None,
                  contact=None, rest_speed_tol_rad_s: float = 0.01) -> PackedObserver:
    """The struct the observer kernels read (mm, rad, s).

    ``sensors`` (:class:`~sheetsteer.sensing.measurement.SensorParams`) gives the
    encoders' resolution, their speed window and the steering noise, ``sensing``
    (:class:`~sheetsteer.sensing.edge_sensors.SensingParams`) the edge sensors' and
    the encoders' speed mode; ``period_s``, the control period, is needed by the
    speed modes (the window in periods) and the Luenberger observer.  ``contact``
    (:class:`~sheetsteer.model.compliance.ContactParams`, compliant plant) gives the
    filter's creep model (:func:`~sheetsteer.estimation.ekf.model_creep`): the nominal
    stiffnesses, friction limit and drag, without the slip fault (a fault the filter
    does not know of).  ``rest_speed_tol_rad_s``, the at-rest limit
    (``final_speed_tol_rad_s``), sets the ``edge_timing`` timeout's default
    (:func:`~sheetsteer.sensing.encoders.timing_timeout_samples`), which ``window_n``
    then holds in place of the window.

    Raises
    ------
    ValueError
        A speed mode or the Luenberger observer without ``period_s``, or
        ``obs_raw_speed`` with the counts.
    """
    mode = ENCODER_SPEEDS.index(sensing.encoder_speed)
    if mode != COUNTS and period_s is None:
        raise ValueError(f"encoder_speed = {sensing.encoder_speed!r} needs the control period")
    kind = OBSERVER_KINDS.index(op.observer)
    if kind == LUENBERGER and period_s is None:
        raise ValueError("observer = 'luenberger' needs the control period")
    if op.obs_raw_speed and mode == COUNTS:
        raise ValueError("obs_raw_speed needs a speed reading: set encoder_speed to 'window' "
                         "or 'edge_timing'")
    out = {}
    if period_s is not None:
        if mode == EDGE_TIMING:
            out["window_n"] = timing_timeout_samples(
                sensors.encoder_counts_per_rev, sensors.speed_window_s,
                sensing.encoder_timeout_s, period_s, rest_speed_tol_rad_s)
        else:
            out["window_n"] = window_samples(sensors.speed_window_s, period_s)
        out["period"] = period_s
    q_theta = 2.0 * math.pi / sensors.encoder_counts_per_rev
    q_steer = math.radians(1e-3 * sensors.steer_resolution_mdeg)
    s_steer = math.radians(1e-3 * sensors.sigma_steer_mdeg) if noise else 0.0
    pitch = 1e-3 * sensing.edge_pixel_um
    s_edge = 1e-3 * sensing.edge_noise_um if noise else 0.0
    if contact is not None:
        cp = compliance.pack_contact(contact)
        out.update(c_long=cp[compliance.C_LONG], c_lat=cp[compliance.C_LAT],
                   c_lim=cp[compliance.C_LIM], drag=cp[compliance.C_DRAG] * op.obs_drag_ratio,
                   rot=cp[compliance.C_ROT])
    out.update(
        q_pos=op.obs_pose_sigma_mm_s ** 2, q_phi=math.radians(op.obs_phi_sigma_deg_s) ** 2,
        q_acc=op.obs_accel_sigma_rad_s2 ** 2,
        q_steer=math.radians(op.obs_steer_rate_sigma_deg_s) ** 2,
        r_theta=q_theta ** 2 / 12.0, q_theta=q_theta,
        r_steer=s_steer ** 2 + q_steer ** 2 / 12.0, q_steer_enc=q_steer, s_steer=s_steer,
        r_edge_scan=s_edge ** 2 + pitch ** 2 / 12.0, gate=op.obs_gate_sigma,
        iterations=op.obs_acquire_iterations, r=r_mm, b=b_mm,
        p0_pos=op.obs_p0_pos_mm ** 2, p0_phi=math.radians(op.obs_p0_phi_deg) ** 2,
        reacquire=op.obs_reacquire_samples, handover_pos=op.obs_acquire_handover_mm,
        handover_phi=math.radians(op.obs_acquire_handover_deg), bin=op.obs_acquire_bin_mm,
        enc_mode=mode, timer_hz=1e6 * sensing.encoder_timer_mhz,
        raw_speed=1.0 if op.obs_raw_speed else 0.0,
        q_creep=op.obs_creep_sigma_mm_s2 ** 2, q_creep_phi=(op.obs_creep_sigma_mm_s2 / b_mm) ** 2,
        kind=kind, l_pose=op.luen_pose_rad_s, l_wheel=op.luen_wheel_rad_s,
        l_steer=op.luen_steer_rad_s, l_skew=op.luen_skew_length_mm, l_creep=op.luen_creep_rad_s,
        f_on=1.0 if op.obs_fault_isolation else 0.0,
        f_alarm=chi2_1_quantile(op.obs_fault_alarm),
        f_suspect=chi2_1_quantile(op.obs_fault_suspect),
        f_window=op.obs_fault_window_s, f_rejoin=op.obs_fault_rejoin_s,
        f_creep=op.obs_fault_creep_mm_s ** 2)
    return PackedObserver(**{k: float(v) for k, v in out.items()})


def initial_estimate(x_nominal: np.ndarray, op: ObserverParams, compliant: bool = False,
                     b_mm: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """The filter's start: the nominal state and its covariance P0 (diagonal).

    ``x_nominal`` is what the machine knows before the first reading: the target
    pose with the nominal wheel speeds (at rest, or at process speed on the fly)
    and the steering at zero.  The wheel angles start at the encoders' zero.  On the
    compliant plant the filter also holds the creep twist, zero to begin with, with
    the 1-sigma ``obs_p0_creep_mm_s`` (its skew part over the nip spacing ``b_mm``).
    """
    n = filter_size(compliant)
    xh = np.zeros(n)
    xh[:N_STATE] = x_nominal
    p = np.zeros((n, n))
    if compliant:
        p[C_X, C_X] = p[C_Y, C_Y] = op.obs_p0_creep_mm_s ** 2
        p[C_PHI, C_PHI] = (op.obs_p0_creep_mm_s / b_mm) ** 2
    p[S.X, S.X] = p[S.Y, S.Y] = op.obs_p0_pos_mm ** 2
    p[S.PHI, S.PHI] = math.radians(op.obs_p0_phi_deg) ** 2
    p[S.THETA1, S.THETA1] = p[S.THETA2, S.THETA2] = 1e-12
    p[S.THETA1_DOT, S.THETA1_DOT] = p[S.THETA2_DOT, S.THETA2_DOT] = op.obs_p0_speed_rad_s ** 2
    p[S.PHI1, S.PHI1] = p[S.PHI2, S.PHI2] = math.radians(0.5) ** 2
    return xh, p


class ObserverArrays(NamedTuple):
    """The arrays one observer runs on (:func:`~sheetsteer.estimation.observer.observer_tick`),
    each of a fixed shape (nf: :func:`filter_size`).  The caller owns them; the kernels
    write them in place."""

    # the observer's state
    xh: np.ndarray  # (nf,) the estimate (the plant state, then the creep twist)
    p: np.ndarray  # (nf, nf) its covariance
    stats: np.ndarray  # (N_STATS,) the counters, then the fault monitor's block
    acq: np.ndarray  # (N_ACQ,) the acquisition's state (estimation.acquisition)
    abuf: np.ndarray  # (ACQ_CAPACITY, N_BUF_COLS) its buffer of readings
    # the sensors' readings and memory
    enc: np.ndarray  # (N_ENC,) the encoders' readings and memory (sensing.encoders)
    ehist: np.ndarray  # (history rows, N_HIST_COLS) the encoders' ring of samples
    readings: EdgeReadings  # the sample's edge readings (N_EDGE each)
    # work space
    w: np.ndarray  # (work_rows(nf), nf) the prediction's block; its last row: the creep
    wv: np.ndarray  # (N_WORK,)
    wm: np.ndarray  # (N_WORK, N_WORK)
    ph: np.ndarray  # (nf,)
    hrow: np.ndarray  # (nf,)


def observer_arrays(xh: np.ndarray, p: np.ndarray, history: int) -> ObserverArrays:
    """Fresh arrays for an observer starting at (``xh``, ``p``) (kept, not copied), with
    ``history`` rows of the encoders' ring
    (:func:`~sheetsteer.sensing.encoders.history_rows`)."""
    nf = xh.shape[0]
    return ObserverArrays(
        xh=xh, p=p, stats=np.zeros(N_STATS), acq=np.zeros(N_ACQ),
        abuf=np.zeros((ACQ_CAPACITY, N_BUF_COLS)), enc=np.zeros(N_ENC),
        ehist=np.zeros((history, N_HIST_COLS)), readings=new_readings(),
        w=np.zeros((work_rows(nf), nf)), wv=np.zeros(N_WORK), wm=np.zeros((N_WORK, N_WORK)),
        ph=np.zeros(nf), hrow=np.zeros(nf))
