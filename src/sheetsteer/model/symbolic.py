"""Symbolic derivation of the steerable-nips model (the one source of truth).

Everything the simulator computes about the mechanism is derived here, with
SymPy, from the contact velocities of the paper's eqs. (1)-(2).  The numeric
module :mod:`sheetsteer.model._generated` is printed from these expressions by
:mod:`sheetsteer.model.codegen`; a test checks that the committed file is what
the derivation prints today, so there is no second hand-typed copy.

Geometry (paper §2.1, Fig. 2)
-----------------------------
* world frame (i_u, j_u): x longitudinal (process direction), y lateral;
* the sheet is a rigid body; (x, y) is its reference point, phi its skew;
* nip 1 (point A) is fixed at (0, +b), nip 2 (point B) at (0, -b);
* wheel k rolls along i_k = (cos phi_k, sin phi_k) with surface speed
  r * theta_k_dot; phi_k is its steering angle.

Units: mm, s, rad throughout.

The derivation
--------------
1. Velocity of the sheet's material point at nip k (eqs. 1-2).
2. The four Pfaffian constraints A(p) p_dot = 0 (eq. 12, corrected): lateral
   components (along j_k) vanish, rolling components (along i_k) equal
   r theta_k_dot.
3. The plant's sheet twist (x_dot, y_dot, phi_dot) is the least-squares fit of
   the four contact equations v_sheet(P_k) = r theta_k_dot i_k.  It equals the
   paper's eqs. (17)-(19): the longitudinal equations are met exactly, and the
   lateral velocity is the mean of the two wheels' (eq. 18), i.e. a violation
   of eq. (20) is shared equally by the two nips as lateral slip +-delta/2.
4. delta = r sin(phi1) theta1_dot - r sin(phi2) theta2_dot (eq. 23).
5. The dynamic model with inputs u = (theta1_ddot, theta2_ddot, phi1_dot,
   phi2_dot) (eqs. 29-32) as x_dot = f(x) + B(x) u on the minimal state
   (x, y, phi, theta1, theta2, theta1_dot, theta2_dot, phi1, phi2).
6. Output derivatives by Lie derivatives: the q1 decoupling pair (C1, E1) for
   outputs (x, y, phi, delta) (eq. 35) and the q2 pair (C2, E2) for (x, delta)
   with the steering held (eq. 40).
"""

from __future__ import annotations

from functools import cache

import sympy as sp

# --- symbols ---------------------------------------------------------------
x, y, phi = sp.symbols("x y phi", real=True)
theta1, theta2 = sp.symbols("theta1 theta2", real=True)
theta1_dot, theta2_dot = sp.symbols("theta1_dot theta2_dot", real=True)
phi1, phi2 = sp.symbols("phi1 phi2", real=True)
r, b = sp.symbols("r b", positive=True)
x_dot, y_dot, phi_dot = sp.symbols("x_dot y_dot phi_dot", real=True)
phi1_dot, phi2_dot = sp.symbols("phi1_dot phi2_dot", real=True)
u1, u2, u3, u4 = sp.symbols("u1 u2 u3 u4", real=True)

#: generalized coordinates p of eq. (12), in the paper's order
P = (x, y, phi, theta1, theta2, phi1, phi2)
#: their velocities p_dot
P_DOT = (x_dot, y_dot, phi_dot, theta1_dot, theta2_dot, phi1_dot, phi2_dot)
#: minimal state of the dynamic model (the paper's 13-state vector less its
#: redundant entries x_dot, y_dot, phi_dot, delta, which are functions of it)
STATE = (x, y, phi, theta1, theta2, theta1_dot, theta2_dot, phi1, phi2)
#: inputs (eq. 29-32): wheel accelerations and steering rates
INPUT = (u1, u2, u3, u4)
#: the arguments every generated numeric function takes, in this order
ARGS = (x, y, phi, theta1_dot, theta2_dot, phi1, phi2, r, b)

NIP_POSITIONS = ((0, b), (0, -b))  # A = nip 1, B = nip 2 (world frame)


def _wheel_axes(steer):
    """Rolling direction i_k and lateral direction j_k of a wheel (eq. 5/14)."""
    return (sp.Matrix([sp.cos(steer), sp.sin(steer)]),
            sp.Matrix([-sp.sin(steer), sp.cos(steer)]))


def contact_velocity(nip: int) -> sp.Matrix:
    """Velocity of the sheet's material point under nip ``nip`` (eqs. 1-2).

    A point of the sheet at world position P moves with
    v = (x_dot - phi_dot (P_y - y), y_dot + phi_dot (P_x - x)).
    """
    px, py = NIP_POSITIONS[nip]
    return sp.Matrix([x_dot - phi_dot * (py - y), y_dot + phi_dot * (px - x)])


@cache
def constraints() -> sp.Matrix:
    """The four constraint functions a_i(p) p_dot (eqs. 8-11, corrected).

    Rows: lateral slip at nip 1, lateral slip at nip 2, rolling slip at nip 1,
    rolling slip at nip 2 (the paper's row order in eq. 12).
    """
    rows = []
    lat, roll = [], []
    for k, (steer, wheel_speed) in enumerate(((phi1, theta1_dot), (phi2, theta2_dot))):
        ik, jk = _wheel_axes(steer)
        v = contact_velocity(k)
        lat.append(sp.expand((v.T * jk)[0]))
        roll.append(sp.expand((v.T * ik)[0] - r * wheel_speed))
    rows = lat + roll
    return sp.Matrix(rows)


@cache
def pfaffian_matrix() -> sp.Matrix:
    """A(p), 4 x 7, such that A(p) p_dot = 0 (eq. 12, corrected)."""
    return constraints().jacobian(sp.Matrix(P_DOT))


@cache
def sheet_twist() -> sp.Matrix:
    """Plant kinematics (x_dot, y_dot, phi_dot) from wheel speeds and steering.

    Least-squares solution of the four contact equations
    v_sheet(P_k) = r theta_k_dot i_k; equals eqs. (17)-(19).
    """
    eqs = []
    for k, (steer, wheel_speed) in enumerate(((phi1, theta1_dot), (phi2, theta2_dot))):
        ik, _ = _wheel_axes(steer)
        v = contact_velocity(k) - r * wheel_speed * ik
        eqs.extend([v[0], v[1]])
    unknowns = sp.Matrix([x_dot, y_dot, phi_dot])
    M = sp.Matrix(eqs).jacobian(unknowns)
    rhs = -(sp.Matrix(eqs) - M * unknowns)
    sol = (M.T * M).LUsolve(M.T * rhs)
    return sp.simplify(sol)


@cache
def constraint_error() -> sp.Expr:
    """delta = r sin(phi1) theta1_dot - r sin(phi2) theta2_dot (eq. 23).

    Derived as the difference of the two wheels' lateral surface velocities,
    which the rigid sheet must carry equally (eqs. 15-16).
    """
    ik1, _ = _wheel_axes(phi1)
    ik2, _ = _wheel_axes(phi2)
    return sp.expand(r * theta1_dot * ik1[1] - r * theta2_dot * ik2[1])


@cache
def kinematic_basis() -> sp.Matrix:
    """A basis G(p) (7 x 3) of the null space of A(p), smooth where it exists.

    Columns: (i) the sheet twist allowed by both lateral constraints, i.e. the
    cross product of their (x_dot, y_dot, phi_dot) coefficient rows, with the
    wheel speeds that roll without slip under it; (ii) phi1_dot; (iii)
    phi2_dot.  Unlike the paper's eq. (22) it has no sin(phi2) denominator; it
    vanishes only where the two lateral constraints coincide (phi1 = phi2 = 0
    mod pi), where A(p) drops to rank 3.
    """
    A = pfaffian_matrix()
    a1 = sp.Matrix([A[0, 0], A[0, 1], A[0, 2]])
    a2 = sp.Matrix([A[1, 0], A[1, 1], A[1, 2]])
    twist = a1.cross(a2)
    # rolling rows: A[2, :3] . twist - r theta1_dot = 0
    th1 = (A[2, 0] * twist[0] + A[2, 1] * twist[1] + A[2, 2] * twist[2]) / r
    th2 = (A[3, 0] * twist[0] + A[3, 1] * twist[1] + A[3, 2] * twist[2]) / r
    g1 = sp.Matrix([twist[0], twist[1], twist[2], th1, th2, 0, 0])
    g2 = sp.Matrix([0, 0, 0, 0, 0, 1, 0])
    g3 = sp.Matrix([0, 0, 0, 0, 0, 0, 1])
    return sp.simplify(sp.Matrix.hstack(g1, g2, g3))


@cache
def kinematic_basis_paper() -> sp.Matrix:
    """The paper's basis, eq. (22): inputs (theta1_dot, phi1_dot, phi2_dot).

    Obtained from eqs. (17)-(19) with theta2_dot eliminated by eq. (20),
    theta2_dot = theta1_dot sin(phi1)/sin(phi2); singular at sin(phi2) = 0.
    """
    ratio = sp.sin(phi1) / sp.sin(phi2)
    tw = sheet_twist().subs(theta2_dot, theta1_dot * ratio)
    col = [sp.simplify(sp.diff(e, theta1_dot)) for e in tw] + [sp.Integer(1), ratio, 0, 0]
    g1 = sp.Matrix(col)
    g2 = sp.Matrix([0, 0, 0, 0, 0, 1, 0])
    g3 = sp.Matrix([0, 0, 0, 0, 0, 0, 1])
    return sp.Matrix.hstack(g1, g2, g3)


@cache
def drift_and_input_matrix() -> tuple[sp.Matrix, sp.Matrix]:
    """f(x), B(x) of the dynamic model x_dot = f(x) + B(x) u (eqs. 29-33).

    State ``STATE``; inputs u = (theta1_ddot, theta2_ddot, phi1_dot, phi2_dot).
    """
    tw = sheet_twist()
    f = sp.Matrix([tw[0], tw[1], tw[2], theta1_dot, theta2_dot, 0, 0, 0, 0])
    B = sp.zeros(9, 4)
    B[5, 0] = 1  # theta1_ddot
    B[6, 1] = 1  # theta2_ddot
    B[7, 2] = 1  # phi1_dot
    B[8, 3] = 1  # phi2_dot
    return f, B


def _lie(h: sp.Expr, vec: sp.Matrix) -> sp.Expr:
    grad = sp.Matrix([h]).jacobian(sp.Matrix(STATE))
    return (grad * vec)[0]


@cache
def output_derivatives_q1() -> tuple[sp.Matrix, sp.Matrix]:
    """C1(x), E1(x) with (x'', y'', phi'', delta') = C1 + E1 u (eq. 35).

    Outputs (x, y, phi) have relative degree 2 and delta relative degree 1.
    """
    f, B = drift_and_input_matrix()
    first = [_lie(h, f) for h in (x, y, phi)]
    rows_c, rows_e = [], []
    for h1 in first:
        rows_c.append(sp.simplify(_lie(h1, f)))
        rows_e.append([sp.simplify(_lie(h1, B[:, k])) for k in range(4)])
    d = constraint_error()
    rows_c.append(sp.simplify(_lie(d, f)))
    rows_e.append([sp.simplify(_lie(d, B[:, k])) for k in range(4)])
    return sp.Matrix(rows_c), sp.Matrix(rows_e)


@cache
def output_derivatives_q2() -> tuple[sp.Matrix, sp.Matrix]:
    """C2(x), E2(x) with (x'', delta') = C2 + E2 (theta1_ddot, theta2_ddot) (eq. 40).

    The steering is held (phi1_dot = phi2_dot = 0) in mode q2.
    """
    C1, E1 = output_derivatives_q1()
    C2 = sp.Matrix([C1[0], C1[3]])
    E2 = sp.Matrix([[E1[0, 0], E1[0, 1]], [E1[3, 0], E1[3, 1]]])
    return C2, E2


def _inverse(mat: sp.Matrix) -> sp.Matrix:
    """mat^-1 as adjugate / det, each entry simplified (the trigonometric identities)."""
    det = sp.trigsimp(sp.factor(mat.det()))
    return (mat.adjugate() / det).applyfunc(lambda e: sp.trigsimp(sp.cancel(sp.expand(e))))


@cache
def decoupling_inverses() -> tuple[sp.Matrix, sp.Matrix]:
    """E1^-1 and E2^-1 in closed form: the laws u = E^-1 (v - C) without a linear solve.

    E1^-1 has 1/theta_i_dot in its last two rows (det E1 = r^4 theta1_dot
    theta2_dot / (2 b)); E2^-1 has 1/(sin(phi1+phi2) - (y/b) sin(phi1-phi2)).
    """
    _, E1 = output_derivatives_q1()
    _, E2 = output_derivatives_q2()
    return _inverse(E1), _inverse(E2)


@cache
def decoupling_determinants() -> tuple[sp.Expr, sp.Expr]:
    """det E1 and det E2, factored."""
    _, E1 = output_derivatives_q1()
    _, E2 = output_derivatives_q2()
    return sp.factor(sp.simplify(E1.det())), sp.factor(sp.simplify(E2.det()))


@cache
def nip_pair_pose() -> sp.Matrix:
    """Pose (X, Y, psi) of the nip pair in the sheet's own frame.

    (X, Y) are the sheet coordinates of the nip midpoint (the world origin),
    psi the angle of the world x axis seen from the sheet.  With the steering
    at zero the nip pair drives on the sheet exactly as a differential-drive
    robot drives on the floor: see :func:`nip_pair_unicycle`.
    """
    rot = sp.Matrix([[sp.cos(phi), sp.sin(phi)], [-sp.sin(phi), sp.cos(phi)]])  # R(-phi)
    pos = rot * sp.Matrix([-x, -y])
    return sp.Matrix([pos[0], pos[1], -phi])


@cache
def nip_pair_unicycle() -> sp.Matrix:
    """(v, omega) of the nip pair as a unicycle on the sheet, zero steering.

    Differentiates :func:`nip_pair_pose` along the kinematics (17)-(19) at
    phi1 = phi2 = 0: v is the speed along the heading psi, omega = psi_dot.
    The lateral speed is identically zero (checked in the tests), which is
    what makes Kanayama's law apply as proven.  Compare eq. (43).
    """
    pose = nip_pair_pose()
    tw = sheet_twist().subs({phi1: 0, phi2: 0})
    rates = pose.jacobian(sp.Matrix([x, y, phi])) * tw
    psi = pose[2]
    v = sp.simplify(rates[0] * sp.cos(psi) + rates[1] * sp.sin(psi))
    return sp.Matrix([v, sp.simplify(rates[2])])


@cache
def nip_pair_lateral_speed() -> sp.Expr:
    """Speed of the nip pair across its heading on the sheet (zero steering); must be 0."""
    pose = nip_pair_pose()
    tw = sheet_twist().subs({phi1: 0, phi2: 0})
    rates = pose.jacobian(sp.Matrix([x, y, phi])) * tw
    psi = pose[2]
    return sp.simplify(-rates[0] * sp.sin(psi) + rates[1] * sp.cos(psi))


v_uni, w_uni = sp.symbols("v omega", real=True)
UNICYCLE_ARGS = (v_uni, w_uni, r, b)


@cache
def wheels_from_unicycle() -> sp.Matrix:
    """Wheel speeds (theta1_dot, theta2_dot) giving the nip pair (v, omega)."""
    vw = nip_pair_unicycle()
    sol = sp.solve([vw[0] - v_uni, vw[1] - w_uni], [theta1_dot, theta2_dot], dict=True)[0]
    return sp.Matrix([sp.simplify(sol[theta1_dot]), sp.simplify(sol[theta2_dot])])


@cache
def contact_jacobian() -> sp.Matrix:
    """J (4 x 3): (v_A, v_B) = J (x_dot, y_dot, phi_dot), the sheet's velocity at the nips.

    Its transpose maps the contact forces (F_A, F_B) to the generalized force
    (F_x, F_y, torque about the reference point) on the sheet.
    """
    v = sp.Matrix.vstack(contact_velocity(0), contact_velocity(1))
    return v.jacobian(sp.Matrix([x_dot, y_dot, phi_dot]))


@cache
def wheel_surface_velocity() -> sp.Matrix:
    """(w_A, w_B): the wheels' surface velocities r theta_k_dot i_k in the world (4 x 1)."""
    i1, _ = _wheel_axes(phi1)
    i2, _ = _wheel_axes(phi2)
    return sp.Matrix.vstack(r * theta1_dot * i1, r * theta2_dot * i2)



#: the steering angles' cosines and sines, as arguments of the ``*_trig`` functions
cos_phi1, sin_phi1, cos_phi2, sin_phi2 = sp.symbols("cos_phi1 sin_phi1 cos_phi2 sin_phi2",
                                                    real=True)
TRIG_ARGS = (x, y, theta1_dot, theta2_dot, cos_phi1, sin_phi1, cos_phi2, sin_phi2, r, b)


def with_steering_trig(mat: sp.Matrix) -> sp.Matrix:
    """``mat`` with cos/sin of the steering angles as the symbols of :data:`TRIG_ARGS`.

    The compiled sampled loop evaluates the plant at RK4's four stages, two of which
    mostly share their steering angles (the midpoints, and the stage that ends a period
    with the one that starts the next), and the constraint error at each sample: it
    computes each angle's sine and cosine once
    (:func:`sheetsteer.model.actuators.steering_trig`).
    """
    out = mat.subs({sp.cos(phi1): cos_phi1, sp.sin(phi1): sin_phi1,
                    sp.cos(phi2): cos_phi2, sp.sin(phi2): sin_phi2})
    if not out.free_symbols <= set(TRIG_ARGS):
        raise ValueError(f"not a function of {TRIG_ARGS}: {out.free_symbols - set(TRIG_ARGS)}")
    return out


# --- the compliant contact's force balance (model/compliance.py) ---------------------------
#: creep forces on the sheet at nip A (f_a1, f_a2) and nip B (f_b1, f_b2), world frame [N]
f_a1, f_a2, f_b1, f_b2 = sp.symbols("f_a1 f_a2 f_b1 f_b2", real=True)
#: symmetric 2 x 2 contact stiffnesses d(force)/d(slip) at nip A and B [N/(mm/s)]
k_a11, k_a12, k_a22 = sp.symbols("k_a11 k_a12 k_a22", real=True)
k_b11, k_b12, k_b22 = sp.symbols("k_b11 k_b12 k_b22", real=True)
NIP_VELOCITY_ARGS = (x, y, x_dot, y_dot, phi_dot, b)
CONTACT_WRENCH_ARGS = (x, y, f_a1, f_a2, f_b1, f_b2, b)
CONTACT_STIFFNESS_ARGS = (x, y, k_a11, k_a12, k_a22, k_b11, k_b12, k_b22, b)


@cache
def nip_velocities() -> sp.Matrix:
    """(v_A, v_B) = J (x_dot, y_dot, phi_dot) (4 x 1): the sheet's velocity under the nips.

    The force balance's slip is this minus :func:`wheel_surface_velocity`; written out
    from :func:`contact_jacobian`, so the compiled solver multiplies only by its
    nonzero entries.
    """
    return contact_jacobian() * sp.Matrix([x_dot, y_dot, phi_dot])


@cache
def contact_wrench() -> sp.Matrix:
    """J^T (F_A, F_B) (3 x 1): the force and torque on the sheet from the contact forces."""
    return contact_jacobian().T * sp.Matrix([f_a1, f_a2, f_b1, f_b2])


@cache
def contact_stiffness() -> sp.Matrix:
    """J_A^T K_A J_A + J_B^T K_B J_B, upper triangle row-major (6 x 1).

    The stiffness of the sheet's twist for contact stiffnesses K_A, K_B: the
    Hessian of the creep potential in (x_dot, y_dot, phi_dot).
    """
    J = contact_jacobian()
    ka = sp.Matrix([[k_a11, k_a12], [k_a12, k_a22]])
    kb = sp.Matrix([[k_b11, k_b12], [k_b12, k_b22]])
    K = J[:2, :].T * ka * J[:2, :] + J[2:, :].T * kb * J[2:, :]
    return sp.Matrix([K[i, j] for i in range(3) for j in range(i, 3)])


# --- edge sensors: where the sheet's edges cross a sensor's line ---------------------------
#: a sensor line's position (x_s for a line along y, y_s for one along x) and the sheet's
#: half-dimension h (W/2 for the side edge, L/2 for the lead edge) [mm]
s_line, h_half = sp.symbols("s_line h_half", real=True)
EDGE_ARGS = (x, y, phi, s_line, h_half)


def sheet_point(u, v) -> sp.Matrix:
    """World position of the sheet point at (u, v) in the sheet's own frame.

    The sheet is a rectangle centred on its reference point (x, y): u along its
    length (the process direction at phi = 0), v across it.
    """
    return sp.Matrix([x + sp.cos(phi) * u - sp.sin(phi) * v,
                      y + sp.sin(phi) * u + sp.cos(phi) * v])


@cache
def side_edge_crossing() -> sp.Matrix:
    """(Y, u): the lower side edge v = -h crossing the world line x = s_line.

    Y [mm] is the world y of the crossing (what a side-edge line sensor across
    that edge reads), u [mm] its place along the edge in the sheet's frame (the
    crossing lies on the sheet while |u| <= L/2).
    """
    u = sp.Symbol("u", real=True)
    pt = sheet_point(u, -h_half)
    u_sol = sp.solve(sp.Eq(pt[0], s_line), u)[0]
    return sp.Matrix([sp.simplify(pt[1].subs(u, u_sol)), sp.simplify(u_sol)])


@cache
def lead_edge_crossing() -> sp.Matrix:
    """(X, v): the lead edge u = +h crossing the world line y = s_line.

    X [mm] is the world x of the crossing (what a lead-edge line sensor along x
    reads), v [mm] its place along the edge (on the sheet while |v| <= W/2).
    """
    v = sp.Symbol("v", real=True)
    pt = sheet_point(h_half, v)
    v_sol = sp.solve(sp.Eq(pt[1], s_line), v)[0]
    return sp.Matrix([sp.simplify(pt[0].subs(v, v_sol)), sp.simplify(v_sol)])


@cache
def side_edge_jacobian() -> sp.Matrix:
    """d Y / d(x, y, phi) of :func:`side_edge_crossing` (1 x 3), the observer's H row."""
    return sp.simplify(sp.Matrix([side_edge_crossing()[0]]).jacobian(sp.Matrix([x, y, phi])))


@cache
def lead_edge_jacobian() -> sp.Matrix:
    """d X / d(x, y, phi) of :func:`lead_edge_crossing` (1 x 3), the observer's H row."""
    return sp.simplify(sp.Matrix([lead_edge_crossing()[0]]).jacobian(sp.Matrix([x, y, phi])))


@cache
def twist_jacobian() -> sp.Matrix:
    """d(x_dot, y_dot, phi_dot) / d(x, y, phi, theta1_dot, theta2_dot, phi1, phi2) (3 x 7).

    The Jacobian of the rigid kinematics (17)-(19); the observer's prediction
    linearizes the plant with it.
    """
    wrt = sp.Matrix([x, y, phi, theta1_dot, theta2_dot, phi1, phi2])
    return sp.simplify(sheet_twist().jacobian(wrt))

#: functions whose arguments are not :data:`ARGS`
SPECIAL_ARGS = {"wheels_from_unicycle": UNICYCLE_ARGS, "side_edge_crossing": EDGE_ARGS,
                "lead_edge_crossing": EDGE_ARGS, "side_edge_jacobian": EDGE_ARGS,
                "lead_edge_jacobian": EDGE_ARGS, "nip_velocities": NIP_VELOCITY_ARGS,
                "contact_wrench": CONTACT_WRENCH_ARGS, "contact_stiffness": CONTACT_STIFFNESS_ARGS,
                "sheet_twist_trig": TRIG_ARGS, "wheel_surface_velocity_trig": TRIG_ARGS,
                "constraint_error_trig": TRIG_ARGS}


def generated_expressions() -> dict[str, sp.Matrix]:
    """The expressions printed into the numeric module, by function name."""
    C1, E1 = output_derivatives_q1()
    C2, E2 = output_derivatives_q2()
    E1_inv, E2_inv = decoupling_inverses()
    return {
        "contact_jacobian": contact_jacobian(),
        "wheel_surface_velocity": wheel_surface_velocity(),
        "nip_pair_pose": nip_pair_pose(),
        "nip_pair_unicycle": nip_pair_unicycle(),
        "wheels_from_unicycle": wheels_from_unicycle(),
        "sheet_twist": sheet_twist(),
        "constraint_error": sp.Matrix([constraint_error()]),
        "pfaffian_matrix": pfaffian_matrix(),
        "kinematic_basis": kinematic_basis(),
        "drift_q1": C1,
        "decoupling_q1": E1,
        "drift_q2": C2,
        "decoupling_q2": E2,
        "twist_jacobian": twist_jacobian(),
        "side_edge_crossing": side_edge_crossing(),
        "lead_edge_crossing": lead_edge_crossing(),
        "side_edge_jacobian": side_edge_jacobian(),
        "lead_edge_jacobian": lead_edge_jacobian(),
        "inverse_decoupling_q1": E1_inv,
        "inverse_decoupling_q2": E2_inv,
        "nip_velocities": nip_velocities(),
        "contact_wrench": contact_wrench(),
        "contact_stiffness": contact_stiffness(),
        "sheet_twist_trig": with_steering_trig(sheet_twist()),
        "wheel_surface_velocity_trig": with_steering_trig(wheel_surface_velocity()),
        "constraint_error_trig": with_steering_trig(sp.Matrix([constraint_error()])),
    }
