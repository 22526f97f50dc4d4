"""An extended Kalman filter of the sheet and the wheels, fed by edge sensors and encoders.

The filter estimates the whole plant state of :mod:`sheetsteer.model.state`
(x, y, phi, both wheel angles, both wheel speeds, both steering angles), so
that its estimate is exactly what the controller reads under ``sensing = "ideal"``.
Once per control period T:

1. **Prediction** by odometry: the held command (clamped to the actuator limits
   the controller knows) drives the wheel speeds and steering; the pose follows
   the nonholonomic kinematics eqs. (17)-(19) (the generated
   :func:`~sheetsteer.model._generated.sheet_twist`), integrated by RK4 over T; on the
   compliant plant plus the creep of the plant's contact model (:func:`model_creep`)
   and the filter's creep states.
   The covariance goes through F = I + T A(x), with A the Jacobian of the plant
   flow; its pose rows are the generated
   :func:`~sheetsteer.model._generated.twist_jacobian`, derived symbolically in
   :func:`sheetsteer.model.symbolic.twist_jacobian`.  The process noise Q is white
   noise on the wheel accelerations, the steering rates and the pose rates (the
   slip and the lags the model leaves out), times T.
2. **Updates**, one scalar reading at a time (no matrix inverse): the wheel
   encoder counts (the angle, to the centre of its count; variance q^2/12), the
   steering encoders, and every edge reading that came (its valid flag set),
   with the derived Jacobians of the edge crossings
   (:mod:`sheetsteer.sensing.edge_sensors`).  An edge reading is ``tau`` old (its
   scans' mean age): the filter predicts it as h(x) - tau H x_dot.  A reading
   whose innovation lies beyond ``obs_gate_sigma`` standard deviations is
   rejected (a biased or stuck sensor).
3. While no edge reading comes, the pose is dead-reckoned and its covariance
   grows with Q: the filter never pretends to see.

**Acquisition.**  From the first sample until the readings fix the pose, the
edge readings do not go through the linearized update: the pose and its
covariance come from a batch Gauss-Newton solve over every reading so far in the
odometry frame, re-linearized each time, with a sensor that sees no edge bounding
its crossing to one end of its view (:mod:`sheetsteer.estimation.acquisition`).  The
filter takes over when the batch's sigmas are within ``obs_acquire_handover_mm``
and ``obs_acquire_handover_deg`` (with three sensors in view: at the first
sample).  Ten rejected readings of one sensor in a row start an acquisition again.

The wheel encoders hand the filter their counts (``encoder_speed = "counts"``,
the default), or a speed instead: counted over a window, or timed between count
edges (:mod:`sheetsteer.sensing.encoders`).  A speed reading is the mean speed
over an interval that ends at or before the sample, so it lags (half its window
for a windowed speed: 2.5 ms for 5 ms, which, fed straight to the controller,
destabilises the 2000/s q3 servo).  The filter predicts each reading at its age
from the accelerations it predicted period by period, so its own speed has no
such lag.

The kernels are plain-float ``@jitable`` functions on arrays the caller owns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.estimation import acquisition, edge_faults, luenberger
from sheetsteer.estimation.acquisition import (
    A_DPHI,
    A_DX,
    A_DY,
    A_ON,
    A_QPHI,
    A_QPOS,
    A_T,
    A_VIEW,
)
from sheetsteer.estimation.edge_faults import FM_BASE, M_USE, N_FM, chi2_1_quantile
from sheetsteer.estimation.luenberger import LUENBERGER, OBSERVER_KINDS
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model import compliance
from sheetsteer.model.actuators import apply_stops, clamp_command
from sheetsteer.model.numeric import plant_rates_into
from sheetsteer.model.params import check_nonnegative, check_positive
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import (
    E_ALONG,
    N_EDGE,
    edge_readings,
    edge_view,
    predicted_reading,
)
from sheetsteer.sensing.encoders import (
    COUNTS,
    ENCODER_SPEEDS,
    W_BASE,
    W_HELD,
    W_PER,
    W_RQ,
    W_STOP,
    W_T1,
    W_T2,
    W_VALID,
    W_Z,
    record_acceleration,
    speed_prediction,
    speed_readings,
    speed_variance,
    window_samples,
)
from sheetsteer.sensing.measurement import quantize


@dataclass(frozen=True)
class ObserverParams:
    """The observer of ``sensing = "edges"`` and its tuning.

    Parameters
    ----------
    observer : {"ekf", "luenberger"}
        The observer's kind: the extended Kalman filter (default; this module), or
        the extended Luenberger observer (:mod:`sheetsteer.estimation.luenberger`: the
        same prediction, corrections with gains placed by ``luen_*``).  The other
        ``obs_*`` parameters serve both: the noise model (the Luenberger observer's
        sigma), the acquisition, the gate.
    obs_accel_sigma_rad_s2 : float
        White-noise density of the wheel acceleration the filter does not know
        [rad/s^2 per sqrt(Hz)]; 1.  The actuators deliver the clamped command (the
        filter's prediction) up to their lags and the stops, so the filter may trust
        it; a speed reading W/2 late tells theta_dot(t) only to within
        sqrt(q_a W / 3) (0.8 rad/s at 20, 0.18 at 1), so it must.  Measured with
        benchmarks/bench_sensing.py at 20, 5 and 1 (all four sections, rigid and
        compliant, counts and 5 ms window; README "Sensing"): the pose estimates,
        the box cases (12/12), the blackout and on the fly (8/8) are the same at all
        three, and 1 is the best at the rest: the wheel speed the controller reads is
        0.021-0.023 rad/s RMS off on the counts (20: 0.068-0.070) and 0.008 on the
        window (20: 0.136), the compliant slip estimate 0.019 / 0.12 mm/s RMS / max
        on the counts (20: 0.046 / 0.50); with a 1 or 5 ms actuator lag the filter
        does not model, 1 still reads the speed best (5 ms, counts: 0.018 against
        0.048 rad/s at 20).
    obs_steer_rate_sigma_deg_s : float
        The same for the steering rate [deg/s per sqrt(Hz)]; 2.
    obs_pose_sigma_mm_s : float
        White-noise density of the sheet's velocity off the rigid kinematics
        [mm/s per sqrt(Hz)] (slip, creep); 0.03.  It sets how fast the filter
        forgets: under one side sensor the skew shows only as the reading drifts
        with x, and a y that may wander by sigma sqrt(t) hides that drift, so a
        smaller value observes the skew sooner (0.3 left the on-the-fly runs
        unregistered); the compliant plant's creep is mostly a steady bias the
        edge readings remove.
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
        reach the solution in 3 (a 4th step moves it by 1e-11 mm); later samples
        move it by micrometres).
    obs_acquire_handover_mm, obs_acquire_handover_deg : float
        The acquisition hands the pose to the filter once the batch's 1-sigma of
        x and y is at most the first [mm] and that of phi at most the second
        [deg]: the information matrix then fixes all three (the largest diagonal
        entry of N^-1 bounds its largest eigenvalue within a factor 3); 0.01 and
        0.01.  At 3 sigma of phi (5.2e-4 rad) the edge model's curvature
        (W/2 phi^2 / 2) is 0.014 um, 1/300 of one reading's 4 um noise, so the
        filter's linearization is exact from there on; three sensors in view meet
        it at the first sample (about 3 um and 0.0017 deg).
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
        (:func:`model_creep`: the drag's steady -D / (2 c_long) = -0.1 mm/s along the
        motion, and the nips' lateral creep while they steer, up to 0.95 mm/s on the
        fly); the states carry what that model leaves out (its parameters' error, a
        nip losing grip).  On the paper scenario (compliant, 15 s) 0.05, 0.1, 0.2, 0.5
        and 2 gave 0.044, 0.045, 0.046, 0.055 and 0.125 mm/s RMS of slip estimate
        error: 0.2, within 4 % of the best, keeps the states able to follow a change
        the model lacks.
    obs_p0_creep_mm_s : float
        Initial 1-sigma of the creep states [mm/s] (compliant plant): the creep
        model's error; 0.05, the steady creep's share of a drag known to +-50 %.
        Along x it is observed only while the lead edge is in view (about 60 ms on
        the fly at 500 mm/s), so the prior sets how far x is dead-reckoned off after:
        on the fly (section (4) of benchmarks/bench_sensing.py) 0.3 left 10-31 um of x
        error at the end, 0.05 1.5-5.7 um, and with the plant's drag 0.1 or 0.3 N
        (the model's 0.2) 13-16 and 22-27 um.
    obs_drag_ratio : float
        The drag the filter's creep model assumes, as a multiple of the plant's
        ``drag_n`` (compliant plant); 1: the model is the plant's.  An experiment on
        the model's error: 2 or 2/3 give the model 0.2 N against a plant's 0.1 or 0.3 N
        (README "Sensing").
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
        reading's coordinate, and 0.58 um in y, the two side sensors' mean (measured
        on the paper scenario: 0.59 um RMS).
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
        coordinate [1/s] (the pose's is ``luen_pose_rad_s``); 10.  The creep's estimate
        differentiates the readings' noise: on the paper scenario (compliant, 15 s) 200,
        50, 20, 10 and 5 gave 0.151, 0.050, 0.028, 0.028 and 0.035 mm/s RMS of slip
        estimate error, and 0.92, 0.71, 0.65, 0.61 and 0.60 um RMS of y error.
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
        for name in ("obs_fault_alarm", "obs_fault_suspect"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < 1.0):
                raise ValueError(f"{name} must be a probability in (0, 1), got {v!r}")
        for name in ("obs_accel_sigma_rad_s2", "obs_steer_rate_sigma_deg_s",
                     "obs_pose_sigma_mm_s", "obs_phi_sigma_deg_s", "obs_gate_sigma",
                     "obs_creep_sigma_mm_s2", "obs_drag_ratio"):
            check_nonnegative(name, getattr(self, name))
        for name in ("obs_p0_pos_mm", "obs_p0_phi_deg", "obs_p0_speed_rad_s",
                     "obs_p0_creep_mm_s",
                     "obs_acquire_handover_mm", "obs_acquire_handover_deg",
                     "obs_acquire_bin_mm", "luen_pose_rad_s", "luen_skew_length_mm",
                     "luen_wheel_rad_s", "luen_steer_rad_s", "luen_creep_rad_s",
                     "obs_fault_window_s", "obs_fault_rejoin_s"):
            check_positive(name, getattr(self, name))
        check_nonnegative("obs_fault_creep_mm_s", self.obs_fault_creep_mm_s)
        for name in ("obs_acquire_iterations", "obs_reacquire_samples"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")


#: indices into the packed observer tuple
(O_Q_POS, O_Q_PHI, O_Q_ACC, O_Q_STEER, O_R_THETA, O_Q_THETA, O_R_STEER, O_Q_STEER_ENC,
 O_S_STEER, O_R_EDGE_SCAN, O_GATE, O_ITER, O_R, O_B, O_P0_POS, O_P0_PHI, O_REACQ,
 O_HAND_POS, O_HAND_PHI, O_BIN, O_ENC_MODE, O_WIN_N, O_PERIOD, O_TIMER_HZ, O_RAW, O_Q_CREEP,
 O_Q_CREEP_PHI, O_KIND, O_L_POSE, O_L_WHEEL, O_L_STEER, O_L_SKEW, O_L_CREEP, O_C_LONG, O_C_LAT,
 O_C_LIM, O_DRAG, O_ROT, O_F_ON, O_F_ALARM, O_F_SUSPECT, O_F_WINDOW, O_F_REJOIN,
 O_F_CREEP) = range(44)
N_OP = 44
#: the filter's extra states on the compliant plant: the creep twist (x_dot, y_dot
#: [mm/s], phi_dot [rad/s]) the sheet moves with on top of the rigid kinematics and the
#: modelled creep (:func:`model_creep`): what the contact model leaves out
C_X, C_Y, C_PHI = N_STATE, N_STATE + 1, N_STATE + 2
N_CREEP = 3


def work_rows(nf: int) -> int:
    """Rows of the work block ``w`` of :func:`ekf_predict` for a filter of size nf: its
    RK4 stages, A and F P (which the corrections reuse as work space), and a last row that
    holds the modelled creep e of the period (:func:`held_creep`)."""
    return 7 + 2 * nf


def filter_size(compliant: bool) -> int:
    """The filter's state length: the plant state, and the creep twist when compliant."""
    return N_STATE + (N_CREEP if compliant else 0)


#: the filter's counters (``stats``): edge readings used, rejected, the sum of their NIS,
#: re-acquisitions, and per sensor the readings in a row the gate rejected; then the
#: sensor fault monitor's block (:mod:`sheetsteer.estimation.edge_faults`, from ``FM_BASE``)
N_STATS = FM_BASE + N_FM


def pack_observer(op: ObserverParams, sensors, sensing, r_mm: float, b_mm: float,
                  noise: bool, period_s: float | None = None,
                  contact=None) -> tuple[float, ...]:
    """The tuple the filter kernels read (mm, rad, s).

    ``sensors`` (:class:`~sheetsteer.sensing.measurement.SensorParams`) gives the
    encoders' resolution, their speed window and the steering noise, ``sensing``
    (:class:`~sheetsteer.sensing.edge_sensors.SensingParams`) the edge sensors' and
    the encoders' speed mode; ``period_s``, the control period, is needed by the
    speed modes (the window in periods).  ``contact``
    (:class:`~sheetsteer.model.compliance.ContactParams`, compliant plant) gives the
    filter's creep model (:func:`model_creep`): the nominal stiffnesses, friction limit
    and drag, without the slip fault (a fault the filter does not know of).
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
    out = [0.0] * N_OP
    out[O_ENC_MODE] = mode
    if period_s is not None:
        out[O_WIN_N] = window_samples(sensors.speed_window_s, period_s)
        out[O_PERIOD] = period_s
    out[O_TIMER_HZ] = 1e6 * sensing.encoder_timer_mhz
    out[O_RAW] = 1.0 if op.obs_raw_speed else 0.0
    out[O_Q_CREEP] = op.obs_creep_sigma_mm_s2 ** 2
    out[O_Q_CREEP_PHI] = (op.obs_creep_sigma_mm_s2 / b_mm) ** 2
    out[O_Q_POS] = op.obs_pose_sigma_mm_s ** 2
    out[O_Q_PHI] = math.radians(op.obs_phi_sigma_deg_s) ** 2
    out[O_Q_ACC] = op.obs_accel_sigma_rad_s2 ** 2
    out[O_Q_STEER] = math.radians(op.obs_steer_rate_sigma_deg_s) ** 2
    q_theta = 2.0 * math.pi / sensors.encoder_counts_per_rev
    out[O_Q_THETA] = q_theta
    out[O_R_THETA] = q_theta ** 2 / 12.0
    q_steer = math.radians(1e-3 * sensors.steer_resolution_mdeg)
    s_steer = math.radians(1e-3 * sensors.sigma_steer_mdeg) if noise else 0.0
    out[O_Q_STEER_ENC] = q_steer
    out[O_S_STEER] = s_steer
    out[O_R_STEER] = s_steer ** 2 + q_steer ** 2 / 12.0
    pitch = 1e-3 * sensing.edge_pixel_um
    s_edge = 1e-3 * sensing.edge_noise_um if noise else 0.0
    out[O_R_EDGE_SCAN] = s_edge ** 2 + pitch ** 2 / 12.0
    out[O_GATE] = op.obs_gate_sigma
    out[O_ITER] = op.obs_acquire_iterations
    out[O_R], out[O_B] = r_mm, b_mm
    out[O_P0_POS] = op.obs_p0_pos_mm ** 2
    out[O_P0_PHI] = math.radians(op.obs_p0_phi_deg) ** 2
    out[O_REACQ] = op.obs_reacquire_samples
    out[O_HAND_POS] = op.obs_acquire_handover_mm
    out[O_HAND_PHI] = math.radians(op.obs_acquire_handover_deg)
    out[O_BIN] = op.obs_acquire_bin_mm
    out[O_KIND] = kind
    out[O_L_POSE], out[O_L_SKEW] = op.luen_pose_rad_s, op.luen_skew_length_mm
    out[O_L_WHEEL], out[O_L_STEER] = op.luen_wheel_rad_s, op.luen_steer_rad_s
    out[O_L_CREEP] = op.luen_creep_rad_s
    if contact is not None:
        cp = compliance.pack_contact(contact)
        out[O_C_LONG], out[O_C_LAT] = cp[compliance.C_LONG], cp[compliance.C_LAT]
        out[O_C_LIM] = cp[compliance.C_LIM]
        out[O_DRAG] = cp[compliance.C_DRAG] * op.obs_drag_ratio
        out[O_ROT] = cp[compliance.C_ROT]
    out[O_F_ON] = 1.0 if op.obs_fault_isolation else 0.0
    out[O_F_ALARM] = chi2_1_quantile(op.obs_fault_alarm)
    out[O_F_SUSPECT] = chi2_1_quantile(op.obs_fault_suspect)
    out[O_F_WINDOW], out[O_F_REJOIN] = op.obs_fault_window_s, op.obs_fault_rejoin_s
    out[O_F_CREEP] = op.obs_fault_creep_mm_s ** 2
    return tuple(float(v) for v in out)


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


# --- the kernels --------------------------------------------------------------------------
@jitable
def held_creep(w):
    """The modelled creep twist e (3) of the period, in the last row of the work block
    (:func:`work_rows`): set by :func:`ekf_predict`, read by the corrections, and the next
    period's warm start."""
    return w[w.shape[0] - 1, 0:3]


@jitable
def model_creep(xs, op, e, tw, s):
    """The creep twist the filter's contact model gives at xs, into ``e`` (3): the
    compliant plant's force balance (:func:`~sheetsteer.model.compliance.compliant_solve`,
    the plant's own equations, with the nominal contact of ``op``) minus the rigid twist
    (eqs. 17-19).  In steady motion it is the drag's creep, -D / (2 c_long) along the
    motion; while the nips steer, the lateral creep of their mismatch.  ``e`` on entry is
    the warm start (the last period's); a balance that does not converge leaves it, and
    without a contact model (``pack_observer`` without ``contact``) it stays as it is
    (zero: the creep states then carry the whole creep).  ``tw`` (3) and ``s`` (4) are
    work space."""
    if not op[O_C_LONG] > 0.0:
        return
    r, b = op[O_R], op[O_B]
    rig = gen.sheet_twist(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                          xs[S.PHI1], xs[S.PHI2], r, b)
    for i in range(3):
        tw[i] = rig[i] + e[i]
    ratio = compliance.compliant_solve(xs, r, b, op[O_C_LONG], op[O_C_LAT], op[O_C_LIM],
                                       op[O_C_LIM], op[O_DRAG], op[O_ROT], tw, s)
    if ratio <= compliance.BALANCE_FAIL_RATIO:  # False for NaN
        for i in range(3):
            e[i] = tw[i] - rig[i]


@jitable
def filter_twist(xs, r, b, e):
    """The sheet twist the filter believes: the generated rigid twist (eqs. 17-19), plus,
    where the filter holds the creep (the compliant plant), the modelled creep ``e``
    (:func:`model_creep`, held over the period) and the creep states."""
    tw = gen.sheet_twist(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                         xs[S.PHI1], xs[S.PHI2], r, b)
    if xs.shape[0] > N_STATE:
        return (tw[0] + e[0] + xs[C_X], tw[1] + e[1] + xs[C_Y], tw[2] + e[2] + xs[C_PHI])
    return (tw[0], tw[1], tw[2])


@jitable
def flow_into(xs, u, r, b, e, dx):
    """The filter's flow f(x) + B u (plain floats) into dx: the rigid plant's (the generated
    twist), the pose moved on by the modelled creep ``e`` and the creep states, which
    themselves stay (a random walk)."""
    plant_rates_into(xs, u, filter_twist(xs, r, b, e), dx)
    for i in range(N_STATE, xs.shape[0]):
        dx[i] = 0.0


@jitable
def slip_estimate(xs, op):
    """The slip velocities (s_A, s_B) [mm/s] the filter's state implies: s_k = J_k tw - w_k
    with the plant's contact Jacobian and wheel surface velocities (the generated
    ``contact_jacobian``, ``wheel_surface_velocity``: the compliant plant's definition,
    :mod:`sheetsteer.model.compliance`) and the filter's twist (rigid + modelled creep at
    xs + creep states)."""
    r, b = op[O_R], op[O_B]
    args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], r, b)
    J = gen.contact_jacobian(*args)
    w = gen.wheel_surface_velocity(*args)
    e = np.zeros(3)
    if xs.shape[0] > N_STATE:
        model_creep(xs, op, e, np.empty(3), np.empty(4))
    tw = filter_twist(xs, r, b, e)
    out = np.empty(4)
    for i in range(4):
        out[i] = J[3 * i] * tw[0] + J[3 * i + 1] * tw[1] + J[3 * i + 2] * tw[2] - w[i]
    return out


@jitable
def flow_jacobian_into(xs, r, b, a):
    """A = d(f + B u)/dx into ``a``: the generated twist Jacobian, the wheel chain, and the
    creep twist's identity into the pose rows (compliant plant)."""
    nf = xs.shape[0]
    for i in range(nf):
        for j in range(nf):
            a[i, j] = 0.0
    for i in range(N_STATE, nf):
        a[i - N_STATE, i] = 1.0
    jt = gen.twist_jacobian(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                            xs[S.PHI1], xs[S.PHI2], r, b)
    cols = (S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2)
    for i in range(3):
        for c in range(7):
            a[i, cols[c]] = jt[7 * i + c]
    a[S.THETA1, S.THETA1_DOT] = 1.0
    a[S.THETA2, S.THETA2_DOT] = 1.0


@jitable
def ekf_predict(xh, p, u_cmd, h, ap, op, w):
    """Prediction over h [s] under the held command ``u_cmd`` (in place on xh, p).

    ``w`` is a (:func:`work_rows` (n), n) work block (n the filter's size; its last row
    keeps the modelled creep across periods, :func:`held_creep`).  The mean: RK4 of the
    rigid plant (with, where held, the modelled creep at the period's start,
    :func:`model_creep`, and the creep states) under the command clamped as the
    actuators clamp it, then the hard stops; the covariance: F P F^T + Q with
    F = I + h A(xh).
    """
    nf = xh.shape[0]
    r, b = op[O_R], op[O_B]
    u = w[0, :4]
    clamp_command(u_cmd, ap, u)
    k1, k2, k3, k4, xs = w[1], w[2], w[3], w[4], w[5]
    e = held_creep(w)
    if nf > N_STATE:  # the creep over the period (k1 is work space until RK4 fills it)
        model_creep(xh, op, e, k1[0:3], k1[3:7])
    a = w[6:6 + nf]
    fp = w[6 + nf:6 + 2 * nf]
    flow_jacobian_into(xh, r, b, a)  # A at the start of the period
    flow_into(xh, u, r, b, e, k1)
    for i in range(nf):
        xs[i] = xh[i] + 0.5 * h * k1[i]
    flow_into(xs, u, r, b, e, k2)
    for i in range(nf):
        xs[i] = xh[i] + 0.5 * h * k2[i]
    flow_into(xs, u, r, b, e, k3)
    for i in range(nf):
        xs[i] = xh[i] + h * k3[i]
    flow_into(xs, u, r, b, e, k4)
    for i in range(nf):
        xh[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    apply_stops(xh, ap)
    # F P F^T with F = I + h A:  FP = P + h A P, then (FP) F^T = FP + h FP A^T
    for i in range(nf):
        for j in range(nf):
            s = p[i, j]
            for m in range(nf):
                s += h * a[i, m] * p[m, j]
            fp[i, j] = s
    for i in range(nf):
        for j in range(nf):
            s = fp[i, j]
            for m in range(nf):
                s += h * fp[i, m] * a[j, m]
            p[i, j] = s
    p[S.X, S.X] += op[O_Q_POS] * h
    p[S.Y, S.Y] += op[O_Q_POS] * h
    p[S.PHI, S.PHI] += op[O_Q_PHI] * h
    p[S.THETA1_DOT, S.THETA1_DOT] += op[O_Q_ACC] * h
    p[S.THETA2_DOT, S.THETA2_DOT] += op[O_Q_ACC] * h
    p[S.PHI1, S.PHI1] += op[O_Q_STEER] * h
    p[S.PHI2, S.PHI2] += op[O_Q_STEER] * h
    if nf > N_STATE:
        p[C_X, C_X] += op[O_Q_CREEP] * h
        p[C_Y, C_Y] += op[O_Q_CREEP] * h
        p[C_PHI, C_PHI] += op[O_Q_CREEP_PHI] * h


@jitable
def scalar_update(xh, p, hrow, innov, rvar, gate, ph):
    """One scalar reading: innovation ``innov``, H row ``hrow`` (9), variance ``rvar``.

    Returns the innovation's normalized square (NIS), or -1 when the gate rejects
    it (``gate`` > 0 and NIS > gate^2).  ``ph`` is a 9-vector of work space.
    """
    for i in range(xh.shape[0]):
        s = 0.0
        for j in range(xh.shape[0]):
            s += p[i, j] * hrow[j]
        ph[i] = s  # P H^T
    s_var = rvar
    for i in range(xh.shape[0]):
        s_var += hrow[i] * ph[i]
    nis = innov * innov / s_var
    if gate > 0.0 and nis > gate * gate:
        return -1.0
    for i in range(xh.shape[0]):
        xh[i] += ph[i] / s_var * innov
    for i in range(xh.shape[0]):
        for j in range(xh.shape[0]):
            p[i, j] -= ph[i] * ph[j] / s_var
    for i in range(xh.shape[0]):  # keep P symmetric against rounding
        for j in range(i + 1, xh.shape[0]):
            m = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = m
            p[j, i] = m
    return nis


@jitable
def encoder_readings(x, noise_k, op, out):
    """What the encoders give at the true state x: the wheel angles at the centre of
    their count, and the steering angles (noise ``noise_k[5:7]``, then quantized)."""
    q = op[O_Q_THETA]
    out[0] = q * (math.floor(x[S.THETA1] / q) + 0.5)
    out[1] = q * (math.floor(x[S.THETA2] / q) + 0.5)
    out[2] = quantize(x[S.PHI1] + op[O_S_STEER] * noise_k[5], op[O_Q_STEER_ENC])
    out[3] = quantize(x[S.PHI2] + op[O_S_STEER] * noise_k[6], op[O_Q_STEER_ENC])


@jitable
def ekf_correct(xh, p, enc, ev, evalid, etau, enscan, ep, op, gate, ph, hrow, stats, e,
                edges=True):
    """All of one sample's readings, in order: encoders (4), then the edge readings
    that came (``edges`` False: the encoders only, while acquiring).  ``stats``: see
    :data:`N_STATS`; ``e`` the modelled creep of the period (:func:`model_creep`)."""
    for i in range(xh.shape[0]):
        hrow[i] = 0.0
    idx = (S.THETA1, S.THETA2, S.PHI1, S.PHI2)
    for m in range(4):
        if m < 2 and op[O_ENC_MODE] != COUNTS:
            continue  # the interface hands a speed, not the counts
        ix = idx[m]
        hrow[ix] = 1.0
        rv = op[O_R_THETA] if m < 2 else op[O_R_STEER]
        scalar_update(xh, p, hrow, enc[m] - xh[ix], rv, 0.0, ph)
        hrow[ix] = 0.0
    if not edges:
        return
    r, b = op[O_R], op[O_B]
    tw = filter_twist(xh, r, b, e)
    for i in range(N_EDGE):
        if evalid[i] <= 0.0:
            continue
        pred, jac = predicted_reading(ep, i, xh[S.X], xh[S.Y], xh[S.PHI], tw, etau[i])
        hrow[S.X], hrow[S.Y], hrow[S.PHI] = jac[0], jac[1], jac[2]
        nis = scalar_update(xh, p, hrow, ev[i] - pred, op[O_R_EDGE_SCAN] / enscan[i], gate, ph)
        if nis < 0.0:
            stats[1] += 1.0
            stats[4 + i] += 1.0
        else:
            stats[0] += 1.0
            stats[2] += nis
            stats[4 + i] = 0.0
    hrow[S.X], hrow[S.Y], hrow[S.PHI] = 0.0, 0.0, 0.0


@jitable
def correct(xh, p, enc, ev, evalid, etau, enscan, ep, op, gate, ph, hrow, stats, edges, w,
            dt):
    """The sample's corrections by the observer's kind (``O_KIND``): :func:`ekf_correct`,
    or the extended Luenberger observer's designed gains
    (:func:`~sheetsteer.estimation.luenberger.encoder_correct`, then
    :func:`~sheetsteer.estimation.luenberger.edge_correct`; ``w``, the prediction's work block,
    serves as work space but for its last row, the period's modelled creep,
    :func:`held_creep`; ``dt`` [s] is the period the encoders were read over)."""
    e = held_creep(w)
    if op[O_KIND] != LUENBERGER:
        ekf_correct(xh, p, enc, ev, evalid, etau, enscan, ep, op, gate, ph, hrow, stats, e,
                    edges)
        return
    luenberger.encoder_correct(xh, p, enc, op[O_ENC_MODE] == COUNTS, dt, op[O_L_WHEEL],
                               op[O_L_STEER], op[O_R_THETA], op[O_R_STEER], hrow, w[0], ph)
    if edges:
        luenberger.edge_correct(xh, p, ev, evalid, etau, enscan, ep,
                                filter_twist(xh, op[O_R], op[O_B], e), op[O_R_EDGE_SCAN],
                                gate, op[O_L_POSE], op[O_L_CREEP], op[O_L_SKEW], stats, w)


@jitable
def acquire_tick(t, xh, p, ev, evalid, etau, enscan, ep, op, acq, abuf, wv, wm, stats, e):
    """One sample of the acquisition (:mod:`sheetsteer.estimation.acquisition`).

    The odometry pose is the (predicted) estimate with the current D taken out,
    o = xh * D^-1; each edge reading that came joins the batch at o moved back by its
    age; the batch (its readings de-weighted by the pose's random walk,
    ``obs_pose_sigma_mm_s`` and ``obs_phi_sigma_deg_s``, over their age) is re-solved
    and the estimate's pose and its covariance become the batch's (uncorrelated with
    the wheel states, which the encoders keep).  Once the
    batch's sigmas are within the hand-over bounds the filter takes over.  ``wv`` (9)
    and ``wm`` (9 x 9) are work space.  The odometry is the filter's prediction, with
    the modelled creep ``e`` and the creep states where held (the compliant plant).
    """
    r, b = op[O_R], op[O_B]
    ix, iy, iphi = acquisition.inverse(acq[A_DX], acq[A_DY], acq[A_DPHI])
    ox, oy, ophi = acquisition.compose(xh[S.X], xh[S.Y], xh[S.PHI], ix, iy, iphi)
    tw = gen.sheet_twist(ox, oy, ophi, xh[S.THETA1_DOT], xh[S.THETA2_DOT], xh[S.PHI1],
                         xh[S.PHI2], r, b)
    if xh.shape[0] > N_STATE:
        tw = (tw[0] + e[0] + xh[C_X], tw[1] + e[1] + xh[C_Y], tw[2] + e[2] + xh[C_PHI])
    along = ep[E_ALONG]  # the side sensors' half-length along their edge: L/2
    acq[A_T], acq[A_QPOS], acq[A_QPHI] = t, op[O_Q_POS], op[O_Q_PHI]
    for i in range(N_EDGE):
        if evalid[i] <= 0.0:
            continue
        tau = etau[i]
        acquisition.push(acq, abuf, i, ev[i], enscan[i] / op[O_R_EDGE_SCAN], ox - tau * tw[0],
                         oy - tau * tw[1], ophi - tau * tw[2], t - tau, op[O_BIN], along)
        stats[0] += 1.0
    acquisition.set_bounds(acq, ep, evalid, ox, oy, ophi, 2.0 / op[O_R_EDGE_SCAN])
    nmat, cov = wm[0:3, 0:3], wm[3:6, 3:6]
    g, step, pose = wv[0:3], wv[3:6], wv[6:9]
    acquisition.solve(acq, abuf, ep, int(op[O_ITER]), nmat, g, step)
    acquisition.pose_and_covariance(acq, ox, oy, ophi, pose, cov)
    xh[S.X], xh[S.Y], xh[S.PHI] = pose[0], pose[1], pose[2]
    for i in range(3):
        for j in range(p.shape[0]):  # the wheels' and the creep's
            p[i, j] = 0.0
            p[j, i] = 0.0
    for i in range(3):
        for j in range(3):
            p[i, j] = cov[i, j]
    hand = op[O_HAND_POS] ** 2
    if cov[0, 0] <= hand and cov[1, 1] <= hand and cov[2, 2] <= op[O_HAND_PHI] ** 2:
        acq[A_ON] = 0.0
        for i in range(N_EDGE):
            stats[4 + i] = 0.0


@jitable
def observer_tick(k, t_prev, t, x_prev, x, u_held, edge_noise_k, state_noise_k, ep, op, ap,
                  xh, p, w, wv, wm, ph, hrow, enc, ev, evalid, etau, enscan, held, stats,
                  acq, abuf, ehist):
    """One control sample of ``sensing = "edges"``: predict over (t_prev, t] under the held
    command (not at k = 0), make the sample's readings from the true states at t_prev and
    t (:func:`~sheetsteer.sensing.edge_sensors.edge_readings`, :func:`encoder_readings`) and
    correct with them: by the acquisition (:func:`acquire_tick`, from k = 0 until the pose
    is observable), then by the filter.  The estimate is left in ``xh``.  ``acq``
    (:data:`~sheetsteer.estimation.acquisition.N_ACQ`) and ``abuf``
    (:data:`~sheetsteer.estimation.acquisition.ACQ_CAPACITY` x
    :data:`~sheetsteer.estimation.acquisition.N_BUF_COLS`) hold the acquisition; ``enc``
    (:data:`~sheetsteer.sensing.encoders.N_ENC`) and ``ehist`` the encoders' readings and
    memory (:mod:`sheetsteer.sensing.encoders`): their speed readings are predicted at their
    age (:func:`speed_updates`)."""
    a1 = a2 = 0.0
    fm = stats[FM_BASE:]  # the sensor fault monitor (model.edge_faults)
    use = fm[M_USE:M_USE + N_EDGE]  # the readings the observer takes
    faults = op[O_F_ON] > 0.0
    dt = t - t_prev if k > 0 and t > t_prev else op[O_PERIOD]
    if k > 0:
        v1, v2 = xh[S.THETA1_DOT], xh[S.THETA2_DOT]
        edge_faults.before_prediction(fm, xh)
        ekf_predict(xh, p, u_held, t - t_prev, ap, op, w)
        h = t - t_prev
        if xh.shape[0] > N_STATE:  # o moves without the creep states' share (the modelled
            # creep, the contact model's at the encoders' wheel speeds, stays)
            edge_faults.after_prediction(fm, xh, h * xh[C_X], h * xh[C_Y], h * xh[C_PHI])
        else:
            edge_faults.after_prediction(fm, xh, 0.0, 0.0, 0.0)
        a1 = (xh[S.THETA1_DOT] - v1) / (t - t_prev)  # the acceleration the filter believes
        a2 = (xh[S.THETA2_DOT] - v2) / (t - t_prev)
    mode = int(op[O_ENC_MODE])
    if mode != COUNTS:
        record_acceleration(ehist, k, a1, a2)
        speed_readings(k, t_prev, t, x_prev, x, mode, int(op[O_WIN_N]), op[O_PERIOD],
                       op[O_TIMER_HZ], op[O_Q_THETA], enc, ehist)
    edge_readings(k, t_prev, t, x_prev, x, edge_noise_k, ep, held, ev, evalid, etau, enscan)
    compliant = xh.shape[0] > N_STATE
    e = held_creep(w)  # the modelled creep of this period (zero when rigid)
    new = edge_faults.monitor(fm, ep, ev, evalid, etau, enscan, t, dt, xh, p,
                              filter_twist(xh, op[O_R], op[O_B], e), op[O_R_EDGE_SCAN],
                              op[O_GATE], op[O_Q_POS], op[O_Q_PHI],
                              op[O_F_CREEP] if compliant else 0.0,
                              op[O_F_CREEP] / op[O_B] ** 2 if compliant else 0.0,
                              op[O_F_ALARM],
                              op[O_F_WINDOW], op[O_F_REJOIN], faults)
    for i in range(N_EDGE):  # covered or clear, where no edge is read (an isolated sensor:
        # unknown)
        acq[A_VIEW + i] = (0.0 if evalid[i] > 0.0 or edge_faults.isolated(fm, i)
                           else edge_view(ep, i, t, x[S.X], x[S.Y], x[S.PHI]))
    encoder_readings(x, state_noise_k, op, enc)
    if mode != COUNTS:  # linear in the state: their place among the updates is immaterial
        speed_updates(xh, p, enc, ehist, k, t, op, ph, hrow, w[0], dt)
    if k == 0:
        acquisition.start(acq, p[S.X, S.X], p[S.Y, S.Y], p[S.PHI, S.PHI])
    if compliant:  # the creep states a faulty sensor dragged go back to where they were,
        # and stay there while it is out (the others cannot tell the creep along its
        # direction from the pose: a random walk there drifts, 0.15 mm/s over 9 s on the
        # paper scenario with side 2 out, 0.7 mm of y)
        if edge_faults.any_isolated(fm):
            edge_faults.restore_creep(fm, xh, N_STATE)
        else:
            edge_faults.keep_creep(fm, xh, N_STATE, t, op[O_F_WINDOW])
    if acq[A_ON] > 0.0:
        for i in range(N_EDGE):  # a sensor isolated now leaves the batch
            if new & (1 << i):
                acquisition.drop_sensor(acq, abuf, i)
        correct(xh, p, enc, ev, use, etau, enscan, ep, op, 0.0, ph, hrow, stats, False, w, dt)
        acquire_tick(t, xh, p, ev, use, etau, enscan, ep, op, acq, abuf, wv, wm, stats, e)
        if acq[A_ON] <= 0.0 and fm[edge_faults.M_SYNC] <= 0.0:
            edge_faults.synchronize(fm, xh)  # the first hand-over: the odometry starts
        return
    correct(xh, p, enc, ev, use, etau, enscan, ep, op, op[O_GATE], ph, hrow, stats, True, w,
            dt)
    worst = 0.0
    iw = 0
    for i in range(N_EDGE):
        if stats[4 + i] > worst:
            worst, iw = stats[4 + i], i
    if worst >= op[O_REACQ]:
        if edge_faults.suspected(fm, iw, t, op[O_F_SUSPECT], faults):
            stats[4 + iw] = 0.0  # the sensor is at fault, not the filter: it is isolated
            if compliant:
                edge_faults.restore_creep(fm, xh, N_STATE)
            return
        # locked onto a wrong pose: acquire it again from here
        # x keeps its own variance while the lead edge is unseen: the side edges do not
        # observe it, and a wide x would wander off with the side readings
        px = op[O_P0_POS] if use[N_EDGE - 1] > 0.0 else p[S.X, S.X]
        acquisition.start(acq, px, op[O_P0_POS], op[O_P0_PHI])
        acquire_tick(t, xh, p, ev, use, etau, enscan, ep, op, acq, abuf, wv, wm, stats, e)
        for i in range(N_EDGE):
            stats[4 + i] = 0.0
        stats[3] += 1.0


@jitable
def speed_updates(xh, p, enc, ehist, k, t, op, ph, hrow, lvec, dt):
    """The wheel-speed readings that came (and the edge timing's standstill bound), each
    predicted over the interval it averages
    (:func:`~sheetsteer.sensing.encoders.speed_prediction`); at k = 0 a wheel without a
    reading holds the filter's speed for the controller's raw view.  The extended
    Luenberger observer corrects with the gain
    :func:`~sheetsteer.estimation.luenberger.first_order_gain` of ``luen_wheel_rad_s`` over
    ``dt`` [s] (``lvec``: work space)."""
    for i in range(xh.shape[0]):
        hrow[i] = 0.0
    for wh in range(2):
        o = W_BASE + wh * W_PER
        ix = S.THETA1_DOT + wh
        if enc[o + W_VALID] > 0.0 or enc[o + W_STOP] > 0.0:
            t1, t2 = enc[o + W_T1], enc[o + W_T2]
            pred = speed_prediction(xh, ehist, k, wh, t, t1, t2)
            z = enc[o + W_Z] if enc[o + W_VALID] > 0.0 else 0.0  # standstill: within +-q/W
            if math.isfinite(pred):
                hrow[ix] = 1.0
                rv = speed_variance(enc[o + W_RQ], op[O_Q_ACC], t, t1, t2)
                if op[O_KIND] == LUENBERGER:
                    for i in range(xh.shape[0]):
                        lvec[i] = 0.0
                    lvec[ix] = luenberger.first_order_gain(op[O_L_WHEEL], dt)
                    luenberger.gain_update(xh, p, hrow, lvec, z - pred, rv, ph)
                else:
                    scalar_update(xh, p, hrow, z - pred, rv, 0.0, ph)
                hrow[ix] = 0.0
        elif k == 0:
            enc[o + W_HELD] = xh[ix]


@jitable
def controller_view(xh, enc, op, y):
    """What the controller reads: the estimate, with the encoders' last speed readings in
    place of the filter's wheel speeds under ``obs_raw_speed``."""
    for i in range(N_STATE):  # the plant state (not the creep twist)
        y[i] = xh[i]
    if op[O_RAW] > 0.0:
        y[S.THETA1_DOT] = enc[W_BASE + W_HELD]
        y[S.THETA2_DOT] = enc[W_BASE + W_PER + W_HELD]
