"""Compliant nips: creep forces at the contacts instead of exact no-slip.

The slip velocity at nip k is the sheet's velocity there minus the wheel's
surface velocity, s_k = J_k tw - w_k (both from the symbolic model:
``contact_jacobian`` and ``wheel_surface_velocity``).  Each contact pushes the
sheet with a creep force

    C_k = R(phi_k) diag(c_long, c_lat) R(phi_k)^T,

linear in the slip with a stiffness c_long along the wheel's rolling direction
and c_lat across it, and smoothly saturated:  F_k = -C_k s_k / sqrt(1 + q/a)
with q = s_k^T C_k s_k and a = F_max^2 / c_long, the gradient of the
convex creep potential a (sqrt(1 + q/a) - 1).  The force tends to F_max along
the rolling direction and F_max sqrt(c_lat/c_long) across it (a friction
ellipse).  The sheet's mass (about 5 g for A4) is neglected, as in the
paper: its twist is the one for which the forces balance,
J^T F(tw) + F_drag(tw) = 0 (force and torque), F_drag being the paper path's
drag on the sheet (``drag_n``, ``drag_rot_nmm_s``).

Without drag and in the linear range this is the weighted least-squares fit
of the contact equations; with c_long = c_lat it is exactly the rigid plant's
eq. (17)-(19) (tests/test_compliance.py checks both).  A nonzero delta then appears as a physical
slip velocity, shared by the nips according to their stiffnesses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.params import check_nonnegative, check_positive
from sheetsteer.model.state import N_STATE, S

PLANTS = ("rigid", "compliant")


@dataclass(frozen=True)
class ContactParams:
    """The contact model.

    Parameters
    ----------
    plant : {"rigid", "compliant"}
        "rigid": exact kinematics, eqs. (17)-(19) (the paper's).  "compliant":
        the creep law above (sampled-data loop only).
    creep_long_n_per_mm_s : float
        Creep stiffness along the rolling direction [N/(mm/s)]; 1.0: 1 mm/s of
        slip under a 2.5 N nip load with a creep coefficient near 0.4 %.
    creep_lat_n_per_mm_s : float
        Creep stiffness across the wheel [N/(mm/s)]; 0.3, a rubber roller is
        laterally softer than along its rolling direction.
    friction_limit_n : float
        Friction limit mu N per nip [N]; 2.0 (mu 0.8 at 2.5 N).
    drag_n : float
        Drag on the sheet from the paper path (guides, baffles) [N], opposing
        its velocity: F = -drag v / sqrt(|v|^2 + (1 mm/s)^2); 0.2 N.  With a
        massless sheet, this load is what makes the nips creep in steady
        motion, and what a nip that loses its grip leaves to the other.
    drag_rot_nmm_s : float
        Viscous resistance of the paper path to the sheet's rotation
        [N mm s]: torque = -drag_rot phi_dot; 100 N mm s.  It keeps the force
        balance well posed when one nip loses its grip.
    slip_fault_wheel : int
        Fault injection: 1 or 2 loses its grip (friction limit x 1e-3) from
        ``slip_fault_at_s`` for ``slip_fault_for_s``; 0 (default) = none.
    slip_fault_at_s, slip_fault_for_s : float
        When, and how long [s].
    """

    plant: str = "rigid"
    creep_long_n_per_mm_s: float = 1.0
    creep_lat_n_per_mm_s: float = 0.3
    friction_limit_n: float = 2.0
    drag_n: float = 0.2
    drag_rot_nmm_s: float = 100.0
    slip_fault_wheel: int = 0
    slip_fault_at_s: float = 0.0
    slip_fault_for_s: float = 0.0

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        check_positive("creep_long_n_per_mm_s", self.creep_long_n_per_mm_s)
        check_positive("creep_lat_n_per_mm_s", self.creep_lat_n_per_mm_s)
        check_positive("friction_limit_n", self.friction_limit_n)
        for name in ("drag_n", "drag_rot_nmm_s"):
            check_nonnegative(name, getattr(self, name))
        if self.slip_fault_wheel not in (0, 1, 2):
            raise ValueError(f"slip_fault_wheel must be 0, 1 or 2, got {self.slip_fault_wheel!r}")
        for name in ("slip_fault_at_s", "slip_fault_for_s"):
            check_nonnegative(name, getattr(self, name))


@jitable
def _stiffness(phi_k, c_long, c_lat):
    c, s = np.cos(phi_k), np.sin(phi_k)
    out = np.empty((2, 2))
    out[0, 0] = c_long * c * c + c_lat * s * s
    out[0, 1] = (c_long - c_lat) * c * s
    out[1, 0] = out[0, 1]
    out[1, 1] = c_long * s * s + c_lat * c * c
    return out


@jitable
def _contact_terms(s, C, a):
    """Potential, force (-gradient) and Hessian of one contact's creep law at slip s."""
    cs = C @ s
    q = s @ cs
    root = np.sqrt(1.0 + q / a)
    phi = q / (root + 1.0)  # = a (root - 1), without the cancellation for large a
    grad = cs / root
    hess = C / root - np.outer(cs, cs) / (a * root ** 3)
    return phi, grad, hess


@jitable
def _balance(tw, J, w, C1, C2, a1, a2, drag, k_rot):
    """Potential P(tw), its gradient (= minus the net force and torque) and Hessian."""
    s = J @ tw - w
    J1, J2 = np.ascontiguousarray(J[:2, :]), np.ascontiguousarray(J[2:, :])
    p1, g1, h1 = _contact_terms(s[:2], C1, a1)
    p2, g2, h2 = _contact_terms(s[2:], C2, a2)
    pot = p1 + p2
    grad = J1.T @ g1 + J2.T @ g2
    hess = J1.T @ h1 @ J1 + J2.T @ h2 @ J2
    m = tw[0] * tw[0] + tw[1] * tw[1] + 1.0
    pot += drag * np.sqrt(m) + 0.5 * k_rot * tw[2] * tw[2]
    grad[0] += drag * tw[0] / np.sqrt(m)
    grad[1] += drag * tw[1] / np.sqrt(m)
    grad[2] += k_rot * tw[2]
    hess[0, 0] += drag * (1.0 / np.sqrt(m) - tw[0] * tw[0] / m ** 1.5)
    hess[1, 1] += drag * (1.0 / np.sqrt(m) - tw[1] * tw[1] / m ** 1.5)
    hess[0, 1] -= drag * tw[0] * tw[1] / m ** 1.5
    hess[1, 0] = hess[0, 1]
    hess[2, 2] += k_rot
    return pot, grad, hess, s


@jitable
def compliant_twist_kernel(xs, r, b, c_long, c_lat, lim1, lim2, drag, k_rot, tw0):
    """(twist (3,), slip (4,)) of the massless sheet on two creeping nips (see module doc).

    The balance of creep forces, drag and torque is the minimum of a strictly
    convex potential, found by Newton's method with a backtracking line search
    from ``tw0`` (a warm start, e.g. the previous solution) or, if ``tw0`` holds
    a NaN, from the linear-creep (weighted least-squares) solution.
    """
    args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], r, b)
    J = np.array(gen.contact_jacobian(*args)).reshape((4, 3))
    w = np.array(gen.wheel_surface_velocity(*args))
    C1 = _stiffness(xs[S.PHI1], c_long, c_lat)
    C2 = _stiffness(xs[S.PHI2], c_long, c_lat)
    a1, a2 = lim1 * lim1 / c_long, lim2 * lim2 / c_long
    W = np.zeros((4, 4))
    W[:2, :2] = C1
    W[2:, 2:] = C2
    if np.all(np.isfinite(tw0)):
        tw = tw0.copy()
    else:
        A = J.T @ W @ J
        A[2, 2] += k_rot
        tw = np.linalg.solve(A, J.T @ W @ w)  # linear creep, no drag
    pot, grad, hess, s = _balance(tw, J, w, C1, C2, a1, a2, drag, k_rot)
    # force scale [N]: creep at the wheels' speeds, and the loads
    f_scale = c_long * (np.abs(w).max() + 1.0) + max(lim1, lim2) + drag
    for _ in range(50):
        if np.sqrt(grad @ grad) <= 1e-10 * f_scale:
            break
        step = -np.linalg.solve(hess, grad)
        decrement = -(grad @ step)  # Newton decrement^2: the predicted fall of the potential
        if decrement <= 0.0:
            break
        lam = 1.0
        accepted = False
        for _k in range(30):
            pot_n, grad_n, hess_n, s_n = _balance(tw + lam * step, J, w, C1, C2, a1, a2, drag,
                                                  k_rot)
            if pot_n < pot - 1e-4 * lam * decrement:
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            break  # no descent left at this precision
        tw = tw + lam * step
        pot, grad, hess, s = pot_n, grad_n, hess_n, s_n
    return tw, s


_COMPILED = None


def _compiled_kernel():
    """The kernel compiled with numba (lazily, cached), or the Python one without numba."""
    global _COMPILED
    if _COMPILED is None:
        try:
            import numba

            _COMPILED = numba.njit(cache=True)(compliant_twist_kernel)
        except ImportError:  # pragma: no cover
            _COMPILED = compliant_twist_kernel
    return _COMPILED


class CompliantContact:
    """Force balance of the massless sheet on two creeping nips."""

    def __init__(self, params: ContactParams, r: float, b: float, compiled: bool = True) -> None:
        self.p, self.r, self.b = params, r, b
        self.kernel = _compiled_kernel() if compiled else compliant_twist_kernel
        self._last = np.full(3, np.nan)

    def friction_limits(self, t: float) -> tuple[float, float]:
        """Friction limit of each nip at time t (with the slip fault, if any)."""
        p = self.p
        lim = [p.friction_limit_n, p.friction_limit_n]
        if p.slip_fault_wheel and p.slip_fault_at_s <= t < p.slip_fault_at_s + p.slip_fault_for_s:
            lim[p.slip_fault_wheel - 1] *= 1e-3
        return lim[0], lim[1]

    def solve(self, t: float, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sheet twist (x_dot, y_dot, phi_dot) and the slip velocities (s_A, s_B) [mm/s]."""
        lim1, lim2 = self.friction_limits(t)
        p = self.p
        tw, s = self.kernel(np.asarray(xs, dtype=float), self.r, self.b,
                            p.creep_long_n_per_mm_s, p.creep_lat_n_per_mm_s, lim1, lim2,
                            p.drag_n, p.drag_rot_nmm_s, self._last)
        self._last = tw  # warm start of the next solve (the same minimum, found faster)
        return tw, s

    def flow(self, t: float, xs: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot of the compliant plant under inputs u (as plant_flow_kernel)."""
        tw, _ = self.solve(t, xs)
        dx = np.empty(N_STATE)
        dx[S.X], dx[S.Y], dx[S.PHI] = tw
        dx[S.THETA1], dx[S.THETA2] = xs[S.THETA1_DOT], xs[S.THETA2_DOT]
        dx[S.THETA1_DOT], dx[S.THETA2_DOT], dx[S.PHI1], dx[S.PHI2] = u
        return dx
