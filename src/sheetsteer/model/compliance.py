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

from sheetsteer.jit import HAVE_NUMBA, Jit, drop_stale_cache, jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.actuators import N_TRIG, steering_trig
from sheetsteer.model.numeric import plant_rates_into, spd_solve3, spd_solve3_adjugate
from sheetsteer.model.ranges import check_fields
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
        check_fields(self)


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


@jitable(refcount=False)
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


# --- the force balance, scalar (allocation free: it runs four times per control period) ---
# The products with the contact Jacobian are the generated nip_velocities, contact_wrench and
# contact_stiffness (J's zeros and ones written out); the creep law and the drag are here.
@jitable
def _stiffness_s(c, s, c_long, c_lat):
    """C_k = R diag(c_long, c_lat) R^T as (c00, c01, c11); c, s: cos and sin of the steering."""
    return (c_long * c * c + c_lat * s * s, (c_long - c_lat) * c * s,
            c_long * s * s + c_lat * c * c)


@jitable
def _net_force(x, y, b, t0, t1, t2, w, C1, C2, ia1, ia2, drag, k_rot):
    """The gradient of the potential P at the twist (t0, t1, t2): minus the net force and torque.

    Returns (g0, g1, g2, s0, s1, s2, s3, cA0, cA1, qA, rootA, 1/rootA, cB0, cB1, qB,
    rootB, 1/rootB, sqrt(1 + |v|^2), its inverse): the slip s = J tw - w at the nips
    and the terms :func:`_potential` and :func:`_hessian` reuse (c = C s, q = s^T C s,
    root = sqrt(1 + q/a) per contact; ``ia`` is 1/a = c_long / F_max^2).
    """
    v = gen.nip_velocities(x, y, t0, t1, t2, b)
    s0, s1, s2, s3 = v[0] - w[0], v[1] - w[1], v[2] - w[2], v[3] - w[3]
    ca0 = C1[0] * s0 + C1[1] * s1
    ca1 = C1[1] * s0 + C1[2] * s1
    qa = s0 * ca0 + s1 * ca1
    ra = math.sqrt(1.0 + qa * ia1)
    ira = 1.0 / ra
    cb0 = C2[0] * s2 + C2[1] * s3
    cb1 = C2[1] * s2 + C2[2] * s3
    qb = s2 * cb0 + s3 * cb1
    rb = math.sqrt(1.0 + qb * ia2)
    irb = 1.0 / rb
    sm = math.sqrt(t0 * t0 + t1 * t1 + 1.0)
    ism = 1.0 / sm
    f = gen.contact_wrench(x, y, ca0 * ira, ca1 * ira, cb0 * irb, cb1 * irb, b)
    return (f[0] + drag * t0 * ism, f[1] + drag * t1 * ism, f[2] + k_rot * t2,
            s0, s1, s2, s3, ca0, ca1, qa, ra, ira, cb0, cb1, qb, rb, irb, sm, ism)


@jitable
def _potential(t0, t1, t2, G, drag, k_rot):
    """P at the twist of ``G`` (:func:`_net_force`'s tuple there).

    Per contact a (root - 1) = q / (root + 1), without the cancellation for large a;
    the drag's drag (sqrt(1 + |v|^2) - 1) likewise: the line search compares
    potentials whose differences near the minimum are far below their rounding.
    """
    return (G[9] / (G[10] + 1.0) + G[14] / (G[15] + 1.0)
            + drag * (t0 * t0 + t1 * t1) / (G[17] + 1.0) + 0.5 * k_rot * t2 * t2)


@jitable
def _hessian(x, y, b, t0, t1, G, C1, C2, ia1, ia2, drag, k_rot):
    """The Hessian of P (upper triangle) at the twist of ``G``.

    Per contact d(C s / root)/ds = C / root - (C s)(C s)^T / (a root^3), mapped to the
    twist by the generated contact_stiffness; the drag's drag (I/m - v v^T/m^3).
    """
    ira, irb = G[11], G[16]
    ka = ia1 * ira * ira * ira
    kb = ia2 * irb * irb * irb
    ca0, ca1, cb0, cb1 = G[7], G[8], G[12], G[13]
    h = gen.contact_stiffness(x, y, C1[0] * ira - ca0 * ca0 * ka, C1[1] * ira - ca0 * ca1 * ka,
                              C1[2] * ira - ca1 * ca1 * ka, C2[0] * irb - cb0 * cb0 * kb,
                              C2[1] * irb - cb0 * cb1 * kb, C2[2] * irb - cb1 * cb1 * kb, b)
    ism = G[18]
    ism3 = ism * ism * ism
    return (h[0] + drag * (ism - t0 * t0 * ism3), h[1] - drag * t0 * t1 * ism3, h[2],
            h[3] + drag * (ism - t1 * t1 * ism3), h[4], h[5] + k_rot)


@jitable(refcount=False, inline=True)
def _solve_balance(x, y, b, w, C1, C2, c_long, lim1, lim2, drag, k_rot, tw, s):
    """:func:`compliant_solve` for the wheels' surface velocities w and stiffnesses C1, C2."""
    ia1, ia2 = c_long / (lim1 * lim1), c_long / (lim2 * lim2)
    if math.isfinite(tw[0]) and math.isfinite(tw[1]) and math.isfinite(tw[2]):
        t0, t1, t2 = tw[0], tw[1], tw[2]
    else:  # linear creep, no drag: (J^T W J + k_rot e3 e3^T) tw = J^T W w
        h = gen.contact_stiffness(x, y, C1[0], C1[1], C1[2], C2[0], C2[1], C2[2], b)
        f = gen.contact_wrench(x, y, C1[0] * w[0] + C1[1] * w[1], C1[1] * w[0] + C1[2] * w[1],
                               C2[0] * w[2] + C2[1] * w[3], C2[1] * w[2] + C2[2] * w[3], b)
        t0, t1, t2 = spd_solve3(h[0], h[1], h[2], h[3], h[4], h[5] + k_rot, f[0], f[1], f[2])
    # force scale [N]: creep at the wheels' speeds, and the loads
    wmax = max(max(abs(w[0]), abs(w[1])), max(abs(w[2]), abs(w[3])))
    f_scale = c_long * (wmax + 1.0) + max(lim1, lim2) + drag
    tol2 = (1e-10 * f_scale) * (1e-10 * f_scale)
    G = _net_force(x, y, b, t0, t1, t2, w, C1, C2, ia1, ia2, drag, k_rot)
    gn2 = G[0] * G[0] + G[1] * G[1] + G[2] * G[2]
    for _ in range(50):
        if gn2 <= tol2:
            break
        H = _hessian(x, y, b, t0, t1, G, C1, C2, ia1, ia2, drag, k_rot)
        g0, g1, g2 = G[0], G[1], G[2]
        d0, d1, d2 = spd_solve3_adjugate(H[0], H[1], H[2], H[3], H[4], H[5], -g0, -g1, -g2)
        decrement = -(g0 * d0 + g1 * d1 + g2 * d2)  # Newton decrement^2: predicted fall
        if not decrement > 0.0:
            break
        pot = math.nan  # P here, evaluated only if the line search needs it
        lam = 1.0
        accepted = False
        trial = G
        tn2 = gn2
        for _k in range(30):
            trial = _net_force(x, y, b, t0 + lam * d0, t1 + lam * d1, t2 + lam * d2, w, C1, C2,
                               ia1, ia2, drag, k_rot)
            tn2 = trial[0] * trial[0] + trial[1] * trial[1] + trial[2] * trial[2]
            if lam == 1.0 and tn2 <= 0.25 * gn2:
                # the full step halves the net force: Newton's quadratic range, where the
                # fall of the potential is below its rounding and Armijo cannot see it
                accepted = True
                break
            if math.isnan(pot):
                pot = _potential(t0, t1, t2, G, drag, k_rot)
            if (_potential(t0 + lam * d0, t1 + lam * d1, t2 + lam * d2, trial, drag, k_rot)
                    < pot - 1e-4 * lam * decrement):
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            break  # no descent left at this precision
        t0, t1, t2 = t0 + lam * d0, t1 + lam * d1, t2 + lam * d2
        G = trial
        gn2 = tn2
    tw[0], tw[1], tw[2] = t0, t1, t2
    s[0], s[1], s[2], s[3] = G[3], G[4], G[5], G[6]
    ratio = math.sqrt(gn2) / f_scale
    if not math.isfinite(ratio) or not math.isfinite(t0 + t1 + t2):
        return math.nan
    return ratio


@jitable(refcount=False)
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
    w = gen.wheel_surface_velocity(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT],
                                   xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2], r, b)
    p1, p2 = xs[S.PHI1], xs[S.PHI2]
    return _solve_balance(xs[S.X], xs[S.Y], b, w,
                          _stiffness_s(math.cos(p1), math.sin(p1), c_long, c_lat),
                          _stiffness_s(math.cos(p2), math.sin(p2), c_long, c_lat), c_long, lim1,
                          lim2, drag, k_rot, tw, s)


#: where :func:`contact_step` keeps its :func:`~sheetsteer.model.actuators.steering_trig` memory
W_STEER = 11
#: where it keeps per nip the steering angle of its last contact stiffness, and that
#: stiffness (c00, c01, c11): W_STIFF + 4 (k - 1) for nip k
W_STIFF = W_STEER + N_TRIG
#: length of the warm-start memory of :func:`contact_step`
N_WARM = W_STIFF + 8
#: two solve times closer than this (relative, plus the same absolute) are one instant
SAME_TIME_REL = 1e-12
#: the warm start's extrapolation reaches at most this many previous gaps ahead
MAX_EXTRAPOLATION = 2.0


@jitable(refcount=False)
def contact_step(t, xs, r, b, cp, warm, s):
    """:func:`compliant_solve` at time t with the packed contact ``cp`` (slip fault included).

    The solve starts from a prediction of its solution: the rigid plant's twist
    at ``xs`` (eqs. 17-19) plus the creep's share e = tw - rigid twist,
    predicted from the last solves.  e is what the slip adds, small and smooth
    where the twist itself changes fast (the wheels and steering move between
    RK4's stages; the rigid twist follows them exactly).  A solve at the same
    time as the last (RK4's two midpoint stages, the stage that ends a period and
    the one that starts the next, whose times may differ by a rounding:
    :data:`SAME_TIME_REL`) takes the last e; a solve later in time the
    straight line through the last two, ``e_a + f (e_a - e_b)``, f = (t - t_a) / (t_a -
    t_b) at most :data:`MAX_EXTRAPOLATION`.  The balance is solved to the same tolerance either way.

    ``warm`` (N_WARM,) is that memory across calls, NaN to begin with:
    ``[tw (3), t_a, e_b (3), t_b, e_a (3)]``, then the steering angles' sines and
    cosines (:func:`~sheetsteer.model.actuators.steering_trig`, from :data:`W_STEER`)
    and the contact stiffnesses there (:data:`W_STIFF`); the twist is left in ``warm[:3]``.
    """
    x, y = xs[S.X], xs[S.Y]
    c1, s1, c2, s2 = steering_trig(xs, warm[W_STEER:])
    c_long, c_lat = cp[C_LONG], cp[C_LAT]
    for k in range(2):
        o = W_STIFF + 4 * k
        a = xs[S.PHI1 + k]
        if a != warm[o]:  # a new angle (always while the memory holds NaN)
            c, sn = (c1, s1) if k == 0 else (c2, s2)
            c00, c01, c11 = _stiffness_s(c, sn, c_long, c_lat)
            warm[o], warm[o + 1], warm[o + 2], warm[o + 3] = a, c00, c01, c11
    args = (x, y, xs[S.THETA1_DOT], xs[S.THETA2_DOT], c1, s1, c2, s2, r, b)
    rig = gen.sheet_twist_trig(*args)  # the rigid plant's (eqs. 17-19)
    w = gen.wheel_surface_velocity_trig(*args)
    ta, tb = warm[3], warm[7]
    e0, e1, e2 = warm[8], warm[9], warm[10]
    # The stage that ends a period and the one that starts the next are the same instant,
    # computed two ways (t0 + h and k T): they may differ by a few ULP.  Such times count
    # as one; extrapolating across that gap multiplied the step by ~2e12.
    if t - ta > SAME_TIME_REL * (1.0 + abs(t)):  # time moved on (False while ta is NaN)
        if ta > tb:  # two solutions at distinct times (False while one is NaN)
            f = min((t - ta) / (ta - tb), MAX_EXTRAPOLATION)
            e0, e1, e2 = e0 + f * (e0 - warm[4]), e1 + f * (e1 - warm[5]), e2 + f * (e2 - warm[6])
        warm[4], warm[5], warm[6], warm[7] = warm[8], warm[9], warm[10], ta
        warm[3] = t
    elif not ta == ta:  # the first solve
        warm[3] = t
    warm[0], warm[1], warm[2] = rig[0] + e0, rig[1] + e1, rig[2] + e2
    lim1, lim2 = friction_limits(t, cp)
    o = W_STIFF
    ratio = _solve_balance(x, y, b, w, (warm[o + 1], warm[o + 2], warm[o + 3]),
                           (warm[o + 5], warm[o + 6], warm[o + 7]), c_long, lim1, lim2,
                           cp[C_DRAG], cp[C_ROT], warm, s)
    warm[8], warm[9], warm[10] = warm[0] - rig[0], warm[1] - rig[1], warm[2] - rig[2]
    return ratio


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


#: the sources the compiled :func:`contact_step` is built from (relative to the package)
SOURCES = ("model/compliance.py", "model/actuators.py", "model/numeric.py",
           "model/_generated.py", "model/state.py", "model/ranges.py")
_COMPILED = None


def _compiled_kernel():
    """:func:`contact_step` compiled with numba (lazily; numba's cache, dropped when one of
    :data:`SOURCES` changes: :func:`sheetsteer.jit.drop_stale_cache`), or Python without numba."""
    global _COMPILED
    if _COMPILED is None:
        if HAVE_NUMBA:
            drop_stale_cache("compliance", SOURCES, folder="model")
            _COMPILED = Jit()(contact_step)
        else:  # pragma: no cover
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
