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
        Bandwidth [1/s] of the wheel-speed servo in q4.  The final approach
        needs no millisecond spin-up: 100/s keeps both closed-loop poles real
        (about -4.2/s and -96/s with K_x = 4/s, so no overshoot) and the flow
        non-stiff.
    plan_gain_scale : float
        On a plan (``reference = "optimal"``), q1's and q2's gains are scaled
        to the plan's bandwidth: k x s, q x s^2, q_delta x s.  20: the pair at
        w_n = 200 rad/s, so w_n T* = 20 for the paper case's 0.10 s plan.  The
        sinusoid is 1.6 s long and forgives 10 rad/s; a plan is not: the
        hand-over to q4 waits for 2 um and 0.002 deg, and q3/q4 correct
        neither y nor phi, so what the sampled start, the noise and the
        saturation leave must decay before the plan ends.  Measured on the
        paper case (seed 0): continuous, any scale from 10 to 40 converges at
        1.142 T* (the start is exact on the plan); on the 2 kHz noisy loop 10
        misses the spec, 20 converges at 1.22 T*, 30 at 1.15, 40 at 1.14.
    plan_steer_servo : float
        On a plan: the servo [1/s] that steers q2 and q3 onto the plan's
        steering (around the plan's steering rate).  1000/s: q3 returns the
        steering from the q1 -> q3 reset at the final stop to the plan's, and
        then to zero, within a few ms; at 2 kHz that is k T = 0.5, which
        passes 0.58 of the 5 mdeg steering noise (q4's slower ``steer_servo``
        holds it afterwards).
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
    approach_servo: float = 100.0
    plan_gain_scale: float = 20.0
    plan_steer_servo: float = 1000.0

    def __post_init__(self) -> None:
        check_fields_positive(self)
