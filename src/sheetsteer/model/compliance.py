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

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.hardware import plant_rates_into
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


#: indices into the packed contact vector (pack_contact)
C_LONG, C_LAT, C_LIM, C_DRAG, C_ROT, C_FAULT_WHEEL, C_FAULT_AT, C_FAULT_FOR = range(8)
N_CONTACT = 8
#: |net force| / force scale above which a force balance counts as not converged: the
#: Newton solve asks for 1e-10, and its line search stops a little above that only at
#: the limit of double precision; a balance this far off is a failed solve
BALANCE_FAIL_RATIO = 1e-6


def pack_contact(params: ContactParams) -> tuple[float, ...]:
    """The contact tuple the kernels read (stiffnesses, limit, drag, the slip fault)."""
    p = params
    return tuple(float(v) for v in (
        p.creep_long_n_per_mm_s, p.creep_lat_n_per_mm_s, p.friction_limit_n, p.drag_n,
        p.drag_rot_nmm_s, p.slip_fault_wheel, p.slip_fault_at_s, p.slip_fault_for_s))


@jitable
def friction_limits(t, cp):
    """Friction limit of each nip at time t [N], with the slip fault (limit x 1e-3), if any."""
    lim1 = cp[C_LIM]
    lim2 = cp[C_LIM]
    w = int(cp[C_FAULT_WHEEL])
    if w != 0 and cp[C_FAULT_AT] <= t < cp[C_FAULT_AT] + cp[C_FAULT_FOR]:
        if w == 1:
            lim1 *= 1e-3
        else:
            lim2 *= 1e-3
    return lim1, lim2


# --- the force balance, scalar (allocation free: it runs five times per control period) ---
@jitable
def _stiffness_s(phi_k, c_long, c_lat):
    """C_k = R diag(c_long, c_lat) R^T as (c00, c01, c11)."""
    c, s = math.cos(phi_k), math.sin(phi_k)
    return (c_long * c * c + c_lat * s * s, (c_long - c_lat) * c * s,
            c_long * s * s + c_lat * c * c)


@jitable
def _creep_s(s0, s1, C, a):
    """One contact's creep potential, force (-gradient) and Hessian at slip (s0, s1)."""
    cs0 = C[0] * s0 + C[1] * s1
    cs1 = C[1] * s0 + C[2] * s1
    q = s0 * cs0 + s1 * cs1
    root = math.sqrt(1.0 + q / a)
    phi = q / (root + 1.0)  # = a (root - 1), without the cancellation for large a
    k = 1.0 / (a * root * root * root)
    return (phi, cs0 / root, cs1 / root, C[0] / root - cs0 * cs0 * k,
            C[1] / root - cs0 * cs1 * k, C[2] / root - cs1 * cs1 * k)


@jitable
def _jhj(a0, a1, a2, b0, b1, b2, h00, h01, h11):
    """The upper triangle of [a; b]^T H [a; b] for the 2 x 3 rows a, b of J."""
    m0 = (h00 * a0 + h01 * b0, h00 * a1 + h01 * b1, h00 * a2 + h01 * b2)
    m1 = (h01 * a0 + h11 * b0, h01 * a1 + h11 * b1, h01 * a2 + h11 * b2)
    return (a0 * m0[0] + b0 * m1[0], a0 * m0[1] + b0 * m1[1], a0 * m0[2] + b0 * m1[2],
            a1 * m0[1] + b1 * m1[1], a1 * m0[2] + b1 * m1[2], a2 * m0[2] + b2 * m1[2])


@jitable
def _potential_s(t0, t1, t2, J, w, C1, C2, a1, a2, drag, k_rot):
    """P(tw), its gradient (minus the net force and torque), Hessian (upper) and the slip.

    Returns (P, g0, g1, g2, h00, h01, h02, h11, h12, h22, s0, s1, s2, s3); J is the
    contact Jacobian as a row-major 12-tuple, w the wheels' surface velocities.
    """
    s0 = J[0] * t0 + J[1] * t1 + J[2] * t2 - w[0]
    s1 = J[3] * t0 + J[4] * t1 + J[5] * t2 - w[1]
    s2 = J[6] * t0 + J[7] * t1 + J[8] * t2 - w[2]
    s3 = J[9] * t0 + J[10] * t1 + J[11] * t2 - w[3]
    pa, ga0, ga1, ha00, ha01, ha11 = _creep_s(s0, s1, C1, a1)
    pb, gb0, gb1, hb00, hb01, hb11 = _creep_s(s2, s3, C2, a2)
    g0 = J[0] * ga0 + J[3] * ga1 + J[6] * gb0 + J[9] * gb1
    g1 = J[1] * ga0 + J[4] * ga1 + J[7] * gb0 + J[10] * gb1
    g2 = J[2] * ga0 + J[5] * ga1 + J[8] * gb0 + J[11] * gb1
    ha = _jhj(J[0], J[1], J[2], J[3], J[4], J[5], ha00, ha01, ha11)
    hb = _jhj(J[6], J[7], J[8], J[9], J[10], J[11], hb00, hb01, hb11)
    v2 = t0 * t0 + t1 * t1
    m = v2 + 1.0
    sm = math.sqrt(m)
    # drag (sqrt(m) - 1), without the constant: the line search compares potentials
    # whose differences near the minimum are far below drag's own rounding
    pot = pa + pb + drag * v2 / (sm + 1.0) + 0.5 * k_rot * t2 * t2
    g0 += drag * t0 / sm
    g1 += drag * t1 / sm
    g2 += k_rot * t2
    m15 = m * sm
    h00 = ha[0] + hb[0] + drag * (1.0 / sm - t0 * t0 / m15)
    h01 = ha[1] + hb[1] - drag * t0 * t1 / m15
    h02 = ha[2] + hb[2]
    h11 = ha[3] + hb[3] + drag * (1.0 / sm - t1 * t1 / m15)
    h12 = ha[4] + hb[4]
    h22 = ha[5] + hb[5] + k_rot
    return pot, g0, g1, g2, h00, h01, h02, h11, h12, h22, s0, s1, s2, s3


@jitable
def _spd_solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2):
    """x = A^-1 b for a symmetric positive definite 3 x 3 A (Cholesky); NaNs if it is not."""
    if not a00 > 0.0:
        return math.nan, math.nan, math.nan
    l00 = math.sqrt(a00)
    l10 = a01 / l00
    l20 = a02 / l00
    d1 = a11 - l10 * l10
    if not d1 > 0.0:
        return math.nan, math.nan, math.nan
    l11 = math.sqrt(d1)
    l21 = (a12 - l20 * l10) / l11
    d2 = a22 - l20 * l20 - l21 * l21
    if not d2 > 0.0:
        return math.nan, math.nan, math.nan
    l22 = math.sqrt(d2)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@jitable
def compliant_solve(xs, r, b, c_long, c_lat, lim1, lim2, drag, k_rot, tw, s):
    """Solve the force balance of the massless sheet on two creeping nips (see module doc).

    The balance of creep forces, drag and torque is the minimum of a strictly
    convex potential, found by Newton's method with a backtracking line search
    from ``tw`` (a warm start, e.g. the previous solution) or, if ``tw`` holds a
    NaN, from the linear-creep (weighted least-squares) solution.  Writes the
    twist into ``tw`` (3,) and the slip velocities (s_A, s_B) into ``s`` (4,);
    returns |net force and torque| / force scale (<= 1e-10 when converged; NaN
    when the balance could not be evaluated).
    """
    args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], r, b)
    J = gen.contact_jacobian(*args)
    w = gen.wheel_surface_velocity(*args)
    C1 = _stiffness_s(xs[S.PHI1], c_long, c_lat)
    C2 = _stiffness_s(xs[S.PHI2], c_long, c_lat)
    a1, a2 = lim1 * lim1 / c_long, lim2 * lim2 / c_long
    if math.isfinite(tw[0]) and math.isfinite(tw[1]) and math.isfinite(tw[2]):
        t0, t1, t2 = tw[0], tw[1], tw[2]
    else:  # linear creep, no drag: (J^T W J + k_rot e3 e3^T) tw = J^T W w
        ha = _jhj(J[0], J[1], J[2], J[3], J[4], J[5], C1[0], C1[1], C1[2])
        hb = _jhj(J[6], J[7], J[8], J[9], J[10], J[11], C2[0], C2[1], C2[2])
        wa0 = C1[0] * w[0] + C1[1] * w[1]
        wa1 = C1[1] * w[0] + C1[2] * w[1]
        wb0 = C2[0] * w[2] + C2[1] * w[3]
        wb1 = C2[1] * w[2] + C2[2] * w[3]
        t0, t1, t2 = _spd_solve3(
            ha[0] + hb[0], ha[1] + hb[1], ha[2] + hb[2], ha[3] + hb[3], ha[4] + hb[4],
            ha[5] + hb[5] + k_rot,
            J[0] * wa0 + J[3] * wa1 + J[6] * wb0 + J[9] * wb1,
            J[1] * wa0 + J[4] * wa1 + J[7] * wb0 + J[10] * wb1,
            J[2] * wa0 + J[5] * wa1 + J[8] * wb0 + J[11] * wb1)
    bal = _potential_s(t0, t1, t2, J, w, C1, C2, a1, a2, drag, k_rot)
    # force scale [N]: creep at the wheels' speeds, and the loads
    wmax = max(max(abs(w[0]), abs(w[1])), max(abs(w[2]), abs(w[3])))
    f_scale = c_long * (wmax + 1.0) + max(lim1, lim2) + drag
    for _ in range(50):
        pot, g0, g1, g2 = bal[0], bal[1], bal[2], bal[3]
        if math.sqrt(g0 * g0 + g1 * g1 + g2 * g2) <= 1e-10 * f_scale:
            break
        d0, d1, d2 = _spd_solve3(bal[4], bal[5], bal[6], bal[7], bal[8], bal[9], -g0, -g1, -g2)
        decrement = -(g0 * d0 + g1 * d1 + g2 * d2)  # Newton decrement^2: predicted fall
        if not decrement > 0.0:
            break
        gnorm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        lam = 1.0
        accepted = False
        for _k in range(30):
            trial = _potential_s(t0 + lam * d0, t1 + lam * d1, t2 + lam * d2, J, w, C1, C2,
                                 a1, a2, drag, k_rot)
            if trial[0] < pot - 1e-4 * lam * decrement:
                accepted = True
                break
            if lam == 1.0 and (math.sqrt(trial[1] * trial[1] + trial[2] * trial[2]
                                         + trial[3] * trial[3]) <= 0.5 * gnorm):
                # the full step halves the net force: Newton's quadratic range, where the
                # fall of the potential is below its rounding and Armijo cannot see it
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            break  # no descent left at this precision
        t0, t1, t2 = t0 + lam * d0, t1 + lam * d1, t2 + lam * d2
        bal = trial
    tw[0], tw[1], tw[2] = t0, t1, t2
    s[0], s[1], s[2], s[3] = bal[10], bal[11], bal[12], bal[13]
    ratio = math.sqrt(bal[1] * bal[1] + bal[2] * bal[2] + bal[3] * bal[3]) / f_scale
    if not math.isfinite(ratio) or not math.isfinite(t0 + t1 + t2):
        return math.nan
    return ratio


#: length of the warm-start memory of :func:`contact_step`
N_WARM = 8
#: two solve times closer than this (relative, plus the same absolute) are one instant
SAME_TIME_REL = 1e-12
#: the warm start's extrapolation reaches at most this many previous gaps ahead
MAX_EXTRAPOLATION = 2.0


@jitable
def contact_step(t, xs, r, b, cp, warm, s):
    """:func:`compliant_solve` at time t with the packed contact ``cp`` (slip fault included).

    ``warm`` (N_WARM,) is the solve's memory across calls, NaN to begin with:
    ``[tw_a (3), t_a, tw_b (3), t_b]``, the last solution (at t_a) and the last
    one at an earlier time.  A solve at the same time as the last (RK4's two
    midpoint stages, the stage that ends a period and the one that starts the
    next) starts from it; a solve later in time starts from the straight line
    through the two, ``tw_a + (t - t_a) (tw_a - tw_b) / (t_a - t_b)``: a start
    O(h^2) from the balance instead of O(h), which saves a Newton iteration on
    about half the stages.  The balance is solved to the same tolerance
    either way.  The twist is left in ``warm[:3]``.
    """
    ta, tb = warm[3], warm[7]
    # The stage that ends a period and the one that starts the next are the same instant,
    # computed two ways (t0 + h and k T): they may differ by a few ULP.  Such times count
    # as one; extrapolating across that gap multiplied the step by ~2e12 (a start far
    # out on the flat, saturated part of the potential that Newton could not always
    # leave: the "force balance did not converge" stops of the sensing studies).
    if t - ta > SAME_TIME_REL * (1.0 + abs(t)):  # time moved on (False while ta is NaN)
        a0, a1, a2 = warm[0], warm[1], warm[2]
        if ta > tb:  # two solutions at distinct times (False while one is NaN)
            f = min((t - ta) / (ta - tb), MAX_EXTRAPOLATION)
            warm[0] = a0 + f * (a0 - warm[4])
            warm[1] = a1 + f * (a1 - warm[5])
            warm[2] = a2 + f * (a2 - warm[6])
        warm[4], warm[5], warm[6], warm[7] = a0, a1, a2, ta
        warm[3] = t
    elif not ta == ta:  # the first solve
        warm[3] = t
    lim1, lim2 = friction_limits(t, cp)
    return compliant_solve(xs, r, b, cp[C_LONG], cp[C_LAT], lim1, lim2, cp[C_DRAG], cp[C_ROT],
                           warm, s)


@jitable
def compliant_twist_kernel(xs, r, b, c_long, c_lat, lim1, lim2, drag, k_rot, tw0):
    """(twist (3,), slip (4,)) of :func:`compliant_solve` from the warm start ``tw0``."""
    tw = tw0.copy()
    s = np.empty(4)
    compliant_solve(xs, r, b, c_long, c_lat, lim1, lim2, drag, k_rot, tw, s)
    return tw, s


# --- the same potential in matrix form: an independent check of the scalar solver ---------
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
    phi = q / (root + 1.0)
    grad = cs / root
    hess = C / root - np.outer(cs, cs) / (a * root ** 3)
    return phi, grad, hess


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


_COMPILED = None


def _compiled_kernel():
    """:func:`contact_step` compiled with numba (lazily, cached), or Python without numba."""
    global _COMPILED
    if _COMPILED is None:
        try:
            import numba

            _COMPILED = numba.njit(cache=True)(contact_step)
        except ImportError:  # pragma: no cover
            _COMPILED = contact_step
    return _COMPILED


class CompliantContact:
    """Force balance of the massless sheet on two creeping nips.

    Every solve warm-starts from the previous ones (:func:`contact_step`);
    ``worst_ratio`` keeps the largest force-balance residual met (see
    :data:`BALANCE_FAIL_RATIO`).
    """

    def __init__(self, params: ContactParams, r: float, b: float, compiled: bool = True) -> None:
        self.p, self.r, self.b = params, r, b
        self.cp = pack_contact(params)
        self.kernel = _compiled_kernel() if compiled else contact_step
        self.warm = np.full(N_WARM, np.nan)  # contact_step's memory
        self.worst_ratio = 0.0
        self.slip = np.full(4, np.nan)  # of the last solve

    def friction_limits(self, t: float) -> tuple[float, float]:
        """Friction limit of each nip at time t (with the slip fault, if any)."""
        return friction_limits(t, self.cp)

    def solve(self, t: float, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sheet twist (x_dot, y_dot, phi_dot) and the slip velocities (s_A, s_B) [mm/s]."""
        s = np.empty(4)
        ratio = self.kernel(t, np.asarray(xs, dtype=float), self.r, self.b, self.cp, self.warm,
                            s)
        if not ratio <= self.worst_ratio and not math.isnan(self.worst_ratio):
            self.worst_ratio = ratio  # NaN counts as the worst, and stays
        self.slip = s
        return self.warm[:3].copy(), s

    @property
    def failed(self) -> bool:
        """A solve so far did not balance the forces (or met a non-finite state)."""
        return not self.worst_ratio <= BALANCE_FAIL_RATIO

    def flow(self, t: float, xs: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot of the compliant plant under inputs u (as plant_flow_kernel)."""
        tw, _ = self.solve(t, xs)
        dx = np.empty(N_STATE)
        plant_rates_into(xs, u, tw, dx)
        return dx
