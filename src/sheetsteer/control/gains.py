"""Controller gains of the five modes, and the choice of the on-the-fly law."""

from __future__ import annotations

from dataclasses import dataclass, replace

from sheetsteer.model.ranges import check_fields

#: the on-the-fly laws (``GainParams.fly_law``; :mod:`sheetsteer.control.precision`)
FLY_LAWS = ("paper", "precision")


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
    hold_servo : float
        Bandwidth a [1/s] of the hold's speed servo (q5,
        :mod:`sheetsteer.control.hold`) on the nip pair's common and
        differential modes.  4/s: a twenty-fifth of q4's turn servo, so the
        wheels take up about a fifth of the wheel-speed estimate's error
        (sqrt(a T / 2) at 2 kHz: 0.032 against q4's 0.16); must be >= 4
        ``hold_pose_gain`` (real poles).
    hold_pose_gain : float
        Pose gain K [1/s] of the hold: the speed it asks for per unit of pose
        error (x_e, and the heading on the spot).  1/s with a = 4/s: a double
        pole at -2/s, e(t) = (e0 + (e0' + 2 e0) t) exp(-2 t).  0 leaves the
        plain stop, w[n+1] = (1 - a T) w[n], with nothing to hold the pose.
        Each term (a and K) may be changed alone; only a >= 4 K is asked.
    hold_accel_rad_s2 : float
        Largest wheel acceleration [rad/s^2] the hold commands.  1 rad/s^2:
        at a = 4/s the hold asks for that only above 0.25 rad/s (2.5 mm/s of
        surface speed), far above what q4 leaves; it bounds what a wild
        estimate can make the wheels do (a 0.1 rad/s error moves a wheel by at
        most 0.5 mrad/s in one 0.5 ms period).
    fly_law : {"paper", "precision"}
        The law of q1 and q2 on the fly (``process_speed_mm_s`` > 0;
        :mod:`sheetsteer.control.precision`).  ``"paper"`` (default): the gains
        above and the rigid kinematics' view of the sheet's speed, today's law.
        ``"precision"``: the gains scaled by ``fly_gain_scale`` and, on the
        compliant plant, the creep feedforward: the wheels are asked for the
        reference speed plus the steady creep of the controller's contact model
        (the filter's: the plant's drag times ``obs_drag_ratio``).  Rest to rest
        both are the same law.
    fly_gain_scale : float
        ``fly_law = "precision"``: q1's and q2's gains on the fly are scaled as
        on a plan, k x s, q x s^2, q_delta x s.  3: the pair at w_n = 30 rad/s,
        so that a lateral error left by the steering-rate limit decays within
        the 0.27 s steering window of a train at 500 mm/s: (1 + w t) exp(-w t)
        leaves 0.3 % of it, where today's 10 rad/s leaves 25 %.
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
    plan_gain_scale: float = 20.0
    plan_steer_servo: float = 1000.0
    hold_servo: float = 4.0
    hold_pose_gain: float = 1.0
    hold_accel_rad_s2: float = 1.0
    fly_law: str = "paper"
    fly_gain_scale: float = 3.0

    def scaled(self, s: float) -> GainParams:
        """q1's and q2's pairs at s times their bandwidth: k x s, q x s^2, q_delta x s
        (a plan's ``plan_gain_scale``, the precision law's ``fly_gain_scale``)."""
        return replace(self, k_x=self.k_x * s, k_y=self.k_y * s, k_phi=self.k_phi * s,
                       q_x=self.q_x * s * s, q_y=self.q_y * s * s, q_phi=self.q_phi * s * s,
                       q_delta=self.q_delta * s)

    def __post_init__(self) -> None:
        if self.fly_law not in FLY_LAWS:
            raise ValueError(f"fly_law must be one of {', '.join(FLY_LAWS)}, got "
                             f"{self.fly_law!r}")
        check_fields(self)  # every gain > 0, the hold's pose gain >= 0 (the plain stop)
