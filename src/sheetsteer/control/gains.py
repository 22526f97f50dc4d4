"""Controller gains of the four modes."""

from __future__ import annotations

from dataclasses import dataclass

from sheetsteer.model.params import check_fields_positive


@dataclass(frozen=True)
class GainParams:
    """Gains of the control laws (paper §3).

    The linearizing modes q1 and q2 impose e'' + k e' + q e = 0 on x, y, phi
    and e' + q e = 0 on delta.  Defaults give a critically damped pair at
    10 rad/s (k = 2 w_n, q = w_n^2): ten times faster than the 1.6 s reference
    so the tracking error stays small, and slow enough that the wheel and
    steering rates they ask for stay moderate.

    Parameters
    ----------
    k_x, k_y, k_phi : float
        Velocity-error gains [1/s] for x, y, phi.
    q_x, q_y, q_phi : float
        Position-error gains [1/s^2] for x, y, phi.
    q_delta : float
        Constraint-error gain [1/s]; 50/s removes a violation of eq. (20)
        within 0.1 s.
    kanayama_kx : float
        Kanayama's K_x [1/s] in q3 and q4 (eq. 46): the final approach to the
        target decays as exp(-K_x t); 4/s brings a 10 mm error to 10 um in
        under 2 s.
    wheel_servo : float
        Bandwidth [1/s] of the wheel-speed servo that turns the Kanayama
        velocity commands into wheel accelerations in q3 and q4.  2000/s
        spins the wheels up to the q1 threshold in well under 1 ms (paper §5).
    steer_servo : float
        Bandwidth [1/s] that holds the steering at zero in q3 and q4.
    approach_servo : float
        Bandwidth a [1/s] of q4's wheel-speed servo on the nip pair's common
        mode (its speed v).  The approach error then obeys
        e'' + a e' + a K_x e = 0; a = 4 K_x = 16/s is the critically damped
        choice, a double pole at -2 K_x = -8/s: an error falls from 10 mm to
        10 um in about 1.2 s, and q4 can start from any speed towards the
        target up to 8/s times the distance without overshoot and without a
        wheel-speed jump (:mod:`sheetsteer.control.kanayama`).  The former
        100/s (poles -4.2 and -96 /s) snapped the wheel speed to K_x x_e
        within 10 ms at the hand-over.  Must be >= 4 K_x (real poles).
    turn_servo : float
        Bandwidth [1/s] of q4's servo on the differential mode (the nip
        pair's turn rate omega).  100/s: four times the lateral loop's rate
        mu |v| at the approach's top speed of about 40 mm/s, so the turn
        follows its command within 0.4 mm of travel.
    approach_min_horizon_mm : float
        Least distance to go d_min [mm] of q4's lateral gains K_y = 6/d^2,
        K_phi = 4/d (:mod:`sheetsteer.control.kanayama`).  1 mm: below it
        the gains stay at 6/mm^2 and 4/mm, so 1 um of position noise asks
        for at most ~6e-3 rad/s of turn at the approach's 1 mm speed (8 mm/s).
    approach_turn_rate : float
        Skew rate k_turn [1/s] of q4: the heading error decays at this rate in
        time, even at rest (it adds to K_phi |v|).  10/s: a quarter of
        ``turn_servo``'s bandwidth (real poles, -11 and -89 /s).
    """

    k_x: float = 20.0
    q_x: float = 100.0
    k_y: float = 20.0
    q_y: float = 100.0
    k_phi: float = 20.0
    q_phi: float = 100.0
    q_delta: float = 50.0
    kanayama_kx: float = 4.0
    wheel_servo: float = 2000.0
    steer_servo: float = 50.0
    approach_servo: float = 16.0
    turn_servo: float = 100.0
    approach_min_horizon_mm: float = 1.0
    approach_turn_rate: float = 10.0

    def __post_init__(self) -> None:
        check_fields_positive(self)
        if self.approach_servo < 4.0 * self.kanayama_kx:
            raise ValueError(
                "approach_servo must be >= 4 kanayama_kx (real q4 poles), got "
                f"{self.approach_servo!r} < 4 * {self.kanayama_kx!r}")
