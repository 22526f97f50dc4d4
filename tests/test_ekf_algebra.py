"""The filter's covariance algebra against the dense textbook forms (numpy): the
prediction's F P F^T + Q with F = I + h A, the scalar Kalman update, and the Luenberger
observer's Joseph form.  The kernels skip the zeros of A, H and the gain (estimation.ekf);
these check that what they skip adds nothing, on a dense, non-symmetric-by-rounding P."""

from __future__ import annotations

import numpy as np
import pytest

from sheetsteer.estimation.ekf import ekf_predict, flow_jacobian_into, scalar_update
from sheetsteer.estimation.luenberger import gain_update
from sheetsteer.estimation.params import (
    ObserverParams,
    filter_size,
    pack_observer,
    work_rows,
)
from sheetsteer.model.actuators import ActuatorParams, pack_actuators
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import SensingParams
from sheetsteer.sensing.measurement import SensorParams

H = 5e-4  # the period [s]
R_MM, B_MM = 10.0, 50.0


def dense_spd(n: int, seed: int) -> np.ndarray:
    """A dense symmetric positive definite n x n matrix (no zero entry)."""
    a = np.random.default_rng(seed).normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


def moving_state(n: int) -> np.ndarray:
    """A state in motion with both nips steered (A has its pose rows' entries)."""
    x = np.zeros(n)
    x[S.X], x[S.Y], x[S.PHI] = 3.0, -1.5, 0.02
    x[S.THETA1_DOT], x[S.THETA2_DOT] = 20.0, 18.0
    x[S.PHI1], x[S.PHI2] = 0.05, -0.03
    return x


@pytest.mark.parametrize("compliant", [False, True])
def test_prediction_covariance_is_the_dense_f_p_ft(compliant):
    n = filter_size(compliant)
    op = pack_observer(ObserverParams(), SensorParams(), SensingParams(), R_MM, B_MM,
                       noise=True, period_s=H)
    ap = pack_actuators(ActuatorParams())
    x0 = moving_state(n)
    p0 = dense_spd(n, 7)
    a = np.zeros((n, n))
    flow_jacobian_into(x0, R_MM, B_MM, a)
    assert np.count_nonzero(a) < n * n // 3  # the sparsity the kernel exploits
    f = np.eye(n) + H * a
    # Q h alone: the same prediction from P = 0 (F 0 F^T = 0)
    q = np.zeros((n, n))
    ekf_predict(x0.copy(), q, np.zeros(4), H, ap, op, np.zeros((work_rows(n), n)))
    assert np.count_nonzero(q - np.diag(np.diag(q))) == 0 and np.all(np.diag(q) >= 0)
    p = p0.copy()
    ekf_predict(x0.copy(), p, np.zeros(4), H, ap, op, np.zeros((work_rows(n), n)))
    want = f @ p0 @ f.T + q
    np.testing.assert_allclose(p, want, rtol=1e-13, atol=1e-13 * np.abs(want).max())


def textbook_update(x, p, h, innov, r):
    """x + K innov, (I - K h) P with K = P h^T / (h P h^T + r), then symmetrized."""
    s = h @ p @ h + r
    k = p @ h / s
    pn = p - np.outer(k, h @ p)
    return x + k * innov, 0.5 * (pn + pn.T), innov * innov / s


@pytest.mark.parametrize("nz", [(S.THETA1,), (S.PHI2,), (S.X, S.Y, S.PHI)],
                         ids=["wheel", "steer", "edge"])
@pytest.mark.parametrize("n", [N_STATE, N_STATE + 3])
def test_scalar_update_is_the_textbook_kalman_update(nz, n):
    rng = np.random.default_rng(11)
    p0 = dense_spd(n, 3)
    p0[0, 1] = np.nextafter(np.nextafter(p0[0, 1], np.inf), np.inf)  # off by two ulps, as a
    # prediction leaves it (the update symmetrizes)
    x0 = rng.normal(size=n)
    h = np.zeros(n)
    h[list(nz)] = rng.uniform(0.5, 1.5, size=len(nz)) if len(nz) > 1 else 1.0
    innov, r = 0.37, 0.02
    x, p, ph = x0.copy(), p0.copy(), np.zeros(n)
    nis = scalar_update(x, p, h.copy(), innov, r, 0.0, ph)
    want_x, want_p, want_nis = textbook_update(x0, 0.5 * (p0 + p0.T), h, innov, r)
    np.testing.assert_allclose(x, want_x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p, want_p, rtol=1e-9, atol=1e-12 * np.abs(want_p).max())
    assert np.array_equal(p, p.T)  # exactly symmetric
    assert nis == pytest.approx(want_nis, rel=1e-12)
    # a gate the innovation exceeds: rejected, nothing moves
    x2, p2 = x0.copy(), p0.copy()
    assert scalar_update(x2, p2, h.copy(), innov, r, 0.5 * np.sqrt(want_nis), ph) == -1.0
    assert np.array_equal(x2, x0) and np.array_equal(p2, p0)


@pytest.mark.parametrize("gains", [{S.THETA1: 0.3, S.THETA1_DOT: 40.0}, {S.PHI1: 0.2}],
                         ids=["wheel", "steer"])
def test_gain_update_is_the_joseph_form(gains):
    n = N_STATE
    p0 = dense_spd(n, 5)
    x0 = np.arange(n, dtype=float)
    ix = min(gains)
    h = np.zeros(n)
    h[ix] = 1.0
    lvec = np.zeros(n)
    for i, g in gains.items():
        lvec[i] = g
    innov, r = -0.11, 0.004
    x, p = x0.copy(), p0.copy()
    gain_update(x, p, h, lvec, innov, r, np.zeros(n))
    m = np.eye(n) - np.outer(lvec, h)
    want = m @ p0 @ m.T + r * np.outer(lvec, lvec)
    np.testing.assert_allclose(x, x0 + lvec * innov, rtol=0, atol=1e-15)
    np.testing.assert_allclose(p, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    untouched = (lvec == 0.0)[:, None] & (lvec == 0.0)[None, :]
    assert np.array_equal(p[untouched], p0[untouched])  # no gain, no change
