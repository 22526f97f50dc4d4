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

import numpy as np

from sheetsteer.estimation.acquisition import ACQ_CAPACITY, N_ACQ, N_BUF_COLS
from sheetsteer.estimation.edge_faults import FM_BASE, isolation_summary
from sheetsteer.estimation.observer import (
    N_OP,
    N_STATS,
    controller_view,
    filter_size,
    initial_estimate,
    observer_tick,
    pack_observer,
    slip_estimate,
    work_rows,
)
from sheetsteer.jit import HAVE_NUMBA
from sheetsteer.model.actuators import pack_actuators
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    N_EP,
    SENSOR_NAMES,
    edge_noise_draws,
    pack_sensing,
)
from sheetsteer.sensing.encoders import N_ENC, N_HIST_COLS, history_rows

#: the sources the compiled observer is built from (relative to the package)
SOURCES = ("engines/sensing.py", "estimation/observer.py", "estimation/luenberger.py",
           "estimation/acquisition.py", "estimation/edge_faults.py",
           "sensing/edge_sensors.py", "sensing/encoders.py",
           "model/_generated.py", "model/actuators.py", "sensing/measurement.py", "model/state.py",
           "model/numeric.py",
           "model/compliance.py")
_TICK = None
_SLIPS = None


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


def idle_kernel_arrays() -> tuple:
    """An ``ob`` tuple of the compiled loop's types for ``sensing = "ideal"`` (never read)."""
    v, m = np.zeros(N_STATE), np.zeros((N_STATE, N_STATE))
    e = np.zeros(N_EDGE)  # the shapes do not matter, only the types
    return (np.zeros(1), v, np.zeros((1, N_EDGE, 1)), (0.0,) * N_EP, (0.0,) * N_OP, v.copy(),
            m, np.zeros((work_rows(N_STATE), N_STATE)), v.copy(), m.copy(), v.copy(), v.copy(),
            np.zeros(N_ENC), e, e.copy(), e.copy(), e.copy(), e.copy(), np.zeros(N_STATS),
            np.zeros((1, N_STATE)), np.zeros((1, 3, 3)), np.zeros(1), np.zeros((1, N_STATE)),
            np.zeros((1, N_EDGE)), np.zeros(N_ACQ), np.zeros((1, N_BUF_COLS)),
            np.zeros((1, N_HIST_COLS)))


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
        Run :func:`~sheetsteer.estimation.observer.observer_tick` compiled by numba
        (default; the same source), or as plain Python (about 100x slower).
    """

    def __init__(self, pb, period_s: float, n_samples: int, state_noise: np.ndarray,
                 compiled: bool = True) -> None:
        sc = pb.scenario
        self._tick = compiled_tick() if compiled and HAVE_NUMBA else observer_tick
        noise = sc.sensors.sensor_noise
        self.ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm,
                               sc.x_target_mm, noise)
        self.compliant = sc.contact.plant == "compliant"
        self.op = pack_observer(sc.observer, sc.sensors, sc.sensing, sc.mechanism.r_mm,
                                sc.mechanism.b_mm, noise, period_s,
                                sc.contact if self.compliant else None)
        self.ap = pack_actuators(sc.actuators)
        self.edge_noise = edge_noise_draws(sc.sensing, sc.sensors.sensor_seed, n_samples,
                                           period_s, noise)
        self.state_noise = state_noise
        self.observer_kind = sc.observer.observer
        self.contact, self.r, self.b = sc.contact, sc.mechanism.r_mm, sc.mechanism.b_mm
        nf = filter_size(self.compliant)  # with the creep twist on the compliant plant
        self.xh, self.p = initial_estimate(nominal_state(sc, pb.x0), sc.observer,
                                           self.compliant, sc.mechanism.b_mm)
        self.w = np.zeros((work_rows(nf), nf))
        self.wv, self.wm = np.zeros(N_STATE), np.zeros((N_STATE, N_STATE))
        self.ph, self.hrow = np.zeros(nf), np.zeros(nf)
        self.enc = np.zeros(N_ENC)  # the encoders' readings and memory
        self.ehist = np.zeros((history_rows(sc.sensors.speed_window_s, period_s), N_HIST_COLS))
        self.y = np.zeros(N_STATE)  # what the controller reads
        self.ev, self.evalid = np.zeros(N_EDGE), np.zeros(N_EDGE)
        self.etau, self.enscan = np.zeros(N_EDGE), np.zeros(N_EDGE)
        self.held = np.full(N_EDGE, np.nan)
        self.stats = np.zeros(N_STATS)
        self.acq = np.zeros(N_ACQ)  # the acquisition (model.acquisition)
        self.abuf = np.zeros((ACQ_CAPACITY, N_BUF_COLS))
        self.x_prev = np.zeros(N_STATE)
        self.t_prev = 0.0
        self.t_prev_arr = np.zeros(1)
        self.k = 0
        self.est = np.full((n_samples, nf), np.nan)  # the filter's state at each sample
        self.cov = np.full((n_samples, 3, 3), np.nan)  # covariance of (x, y [mm], phi [rad])
        self.truth = np.full((n_samples, N_STATE), np.nan)  # the plant state
        self.seen = np.zeros((n_samples, N_EDGE))  # 1.0 where the sensor gave a reading
        self.t = np.full(n_samples, np.nan)

    def step(self, t: float, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """The estimate at sample time t of the true state x (``u_held``: the last command)."""
        k = self.k
        x_prev = x if k == 0 else self.x_prev
        self._tick(k, self.t_prev, t, x_prev, x, np.asarray(u_held, dtype=float),
                   self.edge_noise[k], self.state_noise[k], self.ep, self.op, self.ap, self.xh,
                   self.p, self.w, self.wv, self.wm, self.ph, self.hrow, self.enc,
                   self.ev, self.evalid, self.etau, self.enscan, self.held, self.stats,
                   self.acq, self.abuf, self.ehist)
        controller_view(self.xh, self.enc, self.op, self.y)
        if k < self.est.shape[0]:
            self.est[k] = self.xh
            self.cov[k] = self.p[:3, :3]
            self.truth[k] = x[:N_STATE]
            self.seen[k] = self.evalid > 0
            self.t[k] = t
        self.x_prev[:] = x
        self.t_prev = t
        self.k += 1
        return self.y.copy()

    def records(self) -> dict:
        """The run's records: t, estimate (n, 9), covariance of (x, y, phi) (n, 3, 3), its
        1-sigma (n, 3), the true (x, y, phi), the true plant state (n, 9), and which sensors
        read (n, 3); on the compliant plant also the creep twist the filter holds (n, 3)
        and the slip velocities (s_A, s_B) [mm/s], estimated and true (n, 4)."""
        n = self.k
        sig = np.sqrt(np.maximum(np.diagonal(self.cov[:n], axis1=1, axis2=2), 0.0))
        out = {"t": self.t[:n], "estimate": self.est[:n, :N_STATE], "cov": self.cov[:n],
               "sigma": sig, "truth": self.truth[:n, :3], "truth_state": self.truth[:n],
               "seen": self.seen[:n] > 0.5, "sensors": SENSOR_NAMES}
        if self.compliant:
            est_slip = np.empty((n, 4))
            compiled_slips()(self.est[:n], self.op, est_slip)
            out.update(creep=self.est[:n, N_STATE:], slip_estimate=est_slip,
                       slip_truth=true_slips(self.truth[:n], self.t[:n], self.contact,
                                             self.r, self.b))
        return out

    def kernel_arrays(self) -> tuple:
        """Everything the compiled loop's tick needs, in the order
        :func:`sheetsteer.engines._compiled_loop_kernel.run` reads its ``ob`` tuple."""
        return (self.t_prev_arr, self.x_prev, self.edge_noise, self.ep, self.op, self.xh,
                self.p, self.w, self.wv, self.wm, self.ph, self.hrow, self.enc,
                self.ev, self.evalid, self.etau, self.enscan, self.held, self.stats, self.est,
                self.cov, self.t, self.truth, self.seen, self.acq, self.abuf, self.ehist)

    def ran(self) -> None:
        """The compiled loop ran on these arrays: count the samples it recorded."""
        self.k = int(np.count_nonzero(~np.isnan(self.t)))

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
    used, rejected, nis = float(stats[0]), float(stats[1]), float(stats[2])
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
        "observer_reacquisitions": int(stats[3]),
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
