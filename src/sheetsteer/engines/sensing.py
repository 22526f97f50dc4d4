"""``sensing = "edges"`` in the sampled loop: the edge sensors, the encoders and the filter.

:class:`EdgeObserver` is what the Python sampled loop
(:func:`sheetsteer.engines.python_loop.run`) calls in place of the
ideal measurement: once per control sample it takes the true plant state (to
make the readings from), the command held over the last period, and returns the
filter's estimate of the whole state, which the controller reads.  Everything
it runs is a ``@jitable`` kernel of :mod:`sheetsteer.sensing.edge_sensors` and
:mod:`sheetsteer.estimation.observer`; this class only holds the arrays.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sheetsteer.estimation import edge_faults
from sheetsteer.estimation.edge_faults import FM_BASE, isolation_summary
from sheetsteer.estimation.ekf import slip_estimate
from sheetsteer.estimation.observer import controller_view, observer_tick
from sheetsteer.estimation.params import (
    N_REACQUIRED,
    N_REJECTED,
    N_USED,
    NIS_SUM,
    ObserverArrays,
    PackedObserver,
    initial_estimate,
    observer_arrays,
    pack_observer,
)
from sheetsteer.estimation.raw import N_RAW, pack_raw
from sheetsteer.jit import HAVE_NUMBA, jitable
from sheetsteer.model.actuators import pack_actuators
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    SENSOR_NAMES,
    EdgeTable,
    SensingParams,
    edge_noise_draws,
    pack_sensing,
)
from sheetsteer.sensing.encoders import history_rows

#: the sources the compiled observer is built from (relative to the package); the
#: compiled sampled loop, which calls :func:`sense_and_estimate`, lists them too
SOURCES = ("engines/sensing.py", "estimation/observer.py", "estimation/ekf.py",
           "estimation/params.py", "estimation/luenberger.py",
           "estimation/acquisition.py", "estimation/edge_faults.py", "estimation/raw.py",
           "sensing/edge_sensors.py", "sensing/encoders.py",
           "model/_generated.py", "model/actuators.py", "sensing/measurement.py", "model/state.py",
           "model/numeric.py", "model/ranges.py",
           "model/compliance.py")
_TICK = None
_SAMPLE = None
_SLIPS = None


class ObserverRun(NamedTuple):
    """One run's observer as the sampled loops hand it to :func:`sense_and_estimate`: its
    constants, its arrays, and the records it fills (n: the run's samples, nf:
    :func:`~sheetsteer.estimation.params.filter_size`).  Built by :func:`observer_run`."""

    ep: EdgeTable  # the edge sensors
    op: PackedObserver  # the observer's parameters
    arrays: ObserverArrays  # its estimate, memory and work space
    edge_noise: np.ndarray  # (n, N_EDGE, scans) the scans' standard normals
    t_prev: np.ndarray  # (1,) the last sample's time [s]
    x_prev: np.ndarray  # (N_STATE,) the last sample's true plant state
    est: np.ndarray  # (n, nf) the estimate at each sample
    cov: np.ndarray  # (n, 3, 3) the covariance of (x, y [mm], phi [rad]) at each sample
    t: np.ndarray  # (n,) the sample times [s] (NaN: not reached)
    truth: np.ndarray  # (n, N_STATE) the true plant state at each sample
    seen: np.ndarray  # (n, N_EDGE) 1.0 where the sensor gave a reading
    isolated: np.ndarray  # (n, N_EDGE) 1.0 where the fault monitor held the sensor isolated
    raw: np.ndarray  # (n, N_RAW) the sample's raw readings (estimation.raw.pack_raw)


def observer_run(ep: EdgeTable, op: PackedObserver, xh: np.ndarray, p: np.ndarray,
                 edge_noise: np.ndarray, history: int) -> ObserverRun:
    """Fresh arrays and empty records for a run of ``edge_noise.shape[0]`` samples of an
    observer starting at (``xh``, ``p``) (kept, not copied; ``history``: the encoders' ring
    rows)."""
    n, nf = edge_noise.shape[0], xh.shape[0]
    return ObserverRun(ep=ep, op=op, arrays=observer_arrays(xh, p, history),
                       edge_noise=edge_noise, t_prev=np.zeros(1), x_prev=np.zeros(N_STATE),
                       est=np.full((n, nf), np.nan), cov=np.full((n, 3, 3), np.nan),
                       t=np.full(n, np.nan), truth=np.full((n, N_STATE), np.nan),
                       seen=np.zeros((n, N_EDGE)), isolated=np.zeros((n, N_EDGE)),
                       raw=np.full((n, N_RAW), np.nan))


def idle_kernel_arrays() -> ObserverRun:
    """An :class:`ObserverRun` of the compiled loop's types for ``sensing = "ideal"`` (never
    read): :func:`observer_run` of one sample, a rigid filter and the default parameters."""
    xh, p = np.zeros(N_STATE), np.zeros((N_STATE, N_STATE))
    return observer_run(pack_sensing(SensingParams(), 1.0, 1.0, 0.0, False), PackedObserver(),
                        xh, p, np.zeros((1, N_EDGE, 1)), 1)


@jitable(refcount=False)
def sense_and_estimate(k, t, x, u_held, state_noise_k, ap, run, y):
    """Control sample k at time t [s] of ``sensing = "edges"``: the readings of the true
    plant state ``x`` and the observer's update
    (:func:`~sheetsteer.estimation.observer.observer_tick`, under the command ``u_held``
    held over the last period, with the sample's standard normals ``state_noise_k``), what
    the controller reads into ``y`` (:func:`~sheetsteer.estimation.observer.controller_view`),
    and the sample's records in ``run`` (an :class:`ObserverRun`; ``ap``: the packed
    actuators).  Both sampled loops call this."""
    ob = run.arrays
    observer_tick(k, run.t_prev[0], t, run.x_prev, x, u_held, run.edge_noise[k],
                  state_noise_k, run.ep, run.op, ap, ob)
    controller_view(ob.xh, ob.enc, run.op, y)
    if k < run.t.shape[0]:
        for i in range(ob.xh.shape[0]):  # the filter's state (with the creep twist)
            run.est[k, i] = ob.xh[i]
        for i in range(N_STATE):
            run.truth[k, i] = x[i]
        fm = ob.stats[FM_BASE:]
        for i in range(N_EDGE):
            run.seen[k, i] = 1.0 if ob.readings.valid[i] > 0.0 else 0.0
            run.isolated[k, i] = 1.0 if edge_faults.isolated(fm, i) else 0.0
        for i in range(3):
            for i2 in range(3):
                run.cov[k, i, i2] = ob.p[i, i2]
        pack_raw(ob, run.op, run.raw[k])
        run.t[k] = t
    for i in range(N_STATE):
        run.x_prev[i] = x[i]
    run.t_prev[0] = t


def slip_series(est, op, out):
    """The filter's slip estimates (s_A, s_B) of every recorded estimate row into ``out``."""
    for k in range(est.shape[0]):
        s = slip_estimate(est[k], op)
        for i in range(4):
            out[k, i] = s[i]


def compiled_slips():
    """:func:`slip_series` compiled (numba's cache), or plain Python without numba."""
    global _SLIPS
    if _SLIPS is None:
        if HAVE_NUMBA:
            from sheetsteer.jit import Jit, drop_stale_cache

            drop_stale_cache("sensing", SOURCES)
            _SLIPS = Jit()(slip_series)
        else:  # pragma: no cover
            _SLIPS = slip_series
    return _SLIPS


def true_slips(truth_state, t, contact, r, b) -> np.ndarray:
    """The plant's slip velocities (s_A, s_B) [mm/s] at each recorded sample: the compliant
    plant's force balance (:func:`~sheetsteer.model.compliance.contact_step`, compiled)
    solved at the true state, as the plant solves it at the sample."""
    from sheetsteer.model.compliance import N_WARM, _compiled_kernel, pack_contact

    kern, cp = _compiled_kernel(), pack_contact(contact)
    warm = np.full(N_WARM, np.nan)  # the compiled kernel does not check its length
    out = np.full((truth_state.shape[0], 4), np.nan)
    s = np.empty(4)
    for k in range(truth_state.shape[0]):
        kern(float(t[k]), truth_state[k], r, b, cp, warm, s)
        out[k] = s
    return out


def compiled_tick():
    """:func:`~sheetsteer.estimation.observer.observer_tick` compiled (numba's cache, dropped
    when a source changes)."""
    global _TICK
    if _TICK is None:
        from sheetsteer.jit import Jit, drop_stale_cache

        # numba keeps observer_tick's cache beside its source, estimation/observer.py
        drop_stale_cache("observer", SOURCES, folder="estimation")
        _TICK = Jit()(observer_tick)
    return _TICK


def compiled_sample():
    """:func:`sense_and_estimate` compiled (numba's cache, dropped when a source changes)."""
    global _SAMPLE
    if _SAMPLE is None:
        from sheetsteer.jit import Jit, drop_stale_cache

        drop_stale_cache("sensing", SOURCES)
        _SAMPLE = Jit()(sense_and_estimate)
    return _SAMPLE


def nominal_state(sc, x0: np.ndarray) -> np.ndarray:
    """What the machine knows before the first reading: the target pose (the schedule's
    start on the fly), the initial wheel speeds (at rest, or at process speed), steering 0."""
    xn = np.zeros(N_STATE)
    xn[S.X], xn[S.Y] = sc.x_target_mm, sc.y_target_mm
    xn[S.PHI] = math.radians(sc.phi_target_deg)
    xn[S.THETA1_DOT], xn[S.THETA2_DOT] = x0[S.THETA1_DOT], x0[S.THETA2_DOT]
    return xn


class EdgeObserver:
    """Edge sensors, encoders and the observer (``observer``: the extended Kalman filter or
    the extended Luenberger observer) of one run.

    Parameters
    ----------
    pb : Problem
    period_s : float
        The control period.
    n_samples : int
        Samples of the run (0 .. n_samples - 1).
    state_noise : ndarray (n_samples, 7)
        The run's standard normals (:func:`~sheetsteer.sensing.measurement.noise_draws`);
        the steering encoders read columns 5 and 6, as the ideal measurement does.
    compiled : bool
        Run :func:`sense_and_estimate` compiled by numba (default; the same source), or as
        plain Python (about 100x slower).
    """

    def __init__(self, pb, period_s: float, n_samples: int, state_noise: np.ndarray,
                 compiled: bool = True) -> None:
        sc = pb.scenario
        self._sample = compiled_sample() if compiled and HAVE_NUMBA else sense_and_estimate
        noise = sc.sensors.sensor_noise
        self.compliant = sc.contact.plant == "compliant"
        ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm, sc.x_target_mm,
                          noise)
        self.op = pack_observer(sc.observer, sc.sensors, sc.sensing, sc.mechanism.r_mm,
                                sc.mechanism.b_mm, noise, period_s,
                                sc.contact if self.compliant else None,
                                sc.spec.final_speed_tol_rad_s)
        self.ap = pack_actuators(sc.actuators)
        self.state_noise = state_noise
        self.observer_kind = sc.observer.observer
        self.contact, self.r, self.b = sc.contact, sc.mechanism.r_mm, sc.mechanism.b_mm
        xh, p = initial_estimate(nominal_state(sc, pb.x0), sc.observer, self.compliant,
                                 sc.mechanism.b_mm)
        self.run = observer_run(
            ep, self.op, xh, p,
            edge_noise_draws(sc.sensing, sc.sensors.sensor_seed, n_samples, period_s, noise),
            history_rows(self.op.window_n * period_s, period_s))
        self.y = np.zeros(N_STATE)  # what the controller reads
        self.k = 0

    @property
    def stats(self) -> np.ndarray:
        """The observer's counters and the fault monitor's block
        (:data:`~sheetsteer.estimation.params.N_STATS`)."""
        return self.run.arrays.stats

    def step(self, t: float, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """The estimate at sample time t of the true state x (``u_held``: the last command)."""
        self._sample(self.k, t, x, np.asarray(u_held, dtype=float), self.state_noise[self.k],
                     self.ap, self.run, self.y)
        self.k += 1
        return self.y.copy()

    def records(self) -> dict:
        """The run's records: t, estimate (n, 9), covariance of (x, y, phi) (n, 3, 3), its
        1-sigma (n, 3), the true (x, y, phi), the true plant state (n, 9), which sensors
        read (n, 3) and which the fault monitor held isolated after the sample (n, 3); on the
        compliant plant also the creep twist the filter holds (n, 3)
        and the slip velocities (s_A, s_B) [mm/s], estimated and true (n, 4)."""
        n, run = self.k, self.run
        sig = np.sqrt(np.maximum(np.diagonal(run.cov[:n], axis1=1, axis2=2), 0.0))
        out = {"t": run.t[:n], "estimate": run.est[:n, :N_STATE], "cov": run.cov[:n],
               "sigma": sig, "truth": run.truth[:n, :3], "truth_state": run.truth[:n],
               "seen": run.seen[:n] > 0.5, "isolated": run.isolated[:n] > 0.5,
               "sensors": SENSOR_NAMES, "raw": run.raw[:n]}
        if self.compliant:
            est_slip = np.empty((n, 4))
            compiled_slips()(run.est[:n], self.op, est_slip)
            out.update(creep=run.est[:n, N_STATE:], slip_estimate=est_slip,
                       slip_truth=true_slips(run.truth[:n], run.t[:n], self.contact,
                                             self.r, self.b))
        return out

    def kernel_arrays(self) -> ObserverRun:
        """What the compiled loop's :func:`sense_and_estimate` reads and records."""
        return self.run

    def ran(self) -> None:
        """The compiled loop ran on these arrays: count the samples it recorded."""
        self.k = int(np.count_nonzero(~np.isnan(self.run.t)))

    def report(self, period_s: float) -> dict:
        """The summary's estimation figures (the issue's contract keys) and, under
        ``estimates``, the records they come from (built once: on the compliant plant they
        re-solve the force balance at every sample)."""
        rec = self.records()
        return {**estimation_summary(rec, period_s, self.stats),
                "observer": self.observer_kind, "estimates": rec}


def estimation_summary(rec: dict, period_s: float, stats) -> dict:
    """RMS and maximum estimation errors of x, y [mm] and phi [deg] over the run,
    ``blind_s``: the time with no sheet reading at all (samples without any x period),
    and on the compliant plant the slip estimate's error (:func:`slip_summary`)."""
    err = rec["estimate"][:, :3] - rec["truth"]
    ex, ey, ep = err[:, 0], err[:, 1], np.degrees(err[:, 2])
    blind = ~rec["seen"].any(axis=1)
    used, rejected, nis = float(stats[N_USED]), float(stats[N_REJECTED]), float(stats[NIS_SUM])
    return {
        "sensing": "edges",
        "estimation_rms_x_mm": float(np.sqrt(np.mean(ex ** 2))),
        "estimation_rms_y_mm": float(np.sqrt(np.mean(ey ** 2))),
        "estimation_max_y_mm": float(np.abs(ey).max()),
        "estimation_rms_phi_deg": float(np.sqrt(np.mean(ep ** 2))),
        "estimation_max_x_mm": float(np.abs(ex).max()),
        "estimation_max_phi_deg": float(np.abs(ep).max()),
        "blind_s": float(blind.sum() * period_s),
        "edge_readings_used": int(used),
        "edge_readings_rejected": int(rejected),
        "edge_mean_nis": nis / used if used > 1 else None,
        "observer_reacquisitions": int(stats[N_REACQUIRED]),
        **isolation_summary(np.asarray(stats)[FM_BASE:], SENSOR_NAMES),
        **slip_summary(rec),
    }


def slip_summary(rec: dict) -> dict:
    """Compliant plant: the maximum and RMS over the run of |s_k - s_k_hat| [mm/s], the
    slip velocity estimate's error at either nip (the truth: the plant's force balance)."""
    if "slip_truth" not in rec:
        return {}
    err = rec["slip_estimate"] - rec["slip_truth"]
    per_nip = np.hypot(err[:, [0, 2]], err[:, [1, 3]])
    return {"max_slip_estimate_error_mm_s": float(per_nip.max()),
            "rms_slip_estimate_error_mm_s": float(np.sqrt(np.mean(per_nip ** 2))),
            "max_slip_speed_estimate_mm_s": float(np.hypot(rec["slip_estimate"][:, [0, 2]],
                                                           rec["slip_estimate"][:, [1, 3]]
                                                           ).max())}
