"""The on-the-fly precision law (issue 20, item 4): today's q1 law made fast and creep-aware.

On the compliant plant the sheet moves slower than its wheels: with a massless sheet
the paper path's drag D is carried by the two nips' creep forces, 2 c_long s = D, so
the sheet lags the wheels' surface speed by the steady creep s = D / (2 c_long)
(0.1 mm/s with the default contact).  The controller sees the sheet's speed through
the wheels (q1's outer loop differentiates the pose by the rigid kinematics,
eqs. 17-19), so it believes the sheet faster by s than it is.  Constant creep leaves
the sheet's acceleration alone, so the longitudinal error e = x_ref - x of q1's loop
obeys

    e'' + k e' + q e = k s,

and settles at e = k s / q = 2 s / w_n behind schedule (k = 2 w_n, q = w_n^2): 20 um at
today's 10 rad/s, the bias the train measures at the transfer nip.  The lateral loop
meanwhile decays as (1 + w_n t) exp(-w_n t) from what the steering-rate limit leaves
behind the lateral reference, and at 10 rad/s the 0.27 s steering window of a train at
500 mm/s is too short for it: (1 + w_n t) exp(-w_n t) = 25 % of it is left.

``fly_law = "precision"`` (:class:`~sheetsteer.control.gains.GainParams`) changes two
things on the fly, both packed numbers, so the one law kernel runs in Python, in
numba and in C unchanged and without a controller state:

* the creep feedforward: the wheels are asked for the reference speed plus the creep,
  k (x_ref' + s_model - x_rigid'), so that e'' + k e' + q e = k (s - s_model): with the
  model right the bias is gone, with it off by a fraction f what is left is f times the
  bias of the same gains;
  ``s_model`` is :func:`steady_creep_mm_s`, the plant's own force balance
  (:func:`~sheetsteer.model.compliance.compliant_solve`) at the process speed under
  the drag the filter assumes (``drag_n`` x ``obs_drag_ratio``);
* the gains: q1's and q2's scaled by ``fly_gain_scale`` as on a plan (k x s,
  q x s^2), a faster loop for the lateral error and a smaller share of any creep the
  model misses.

Integral action would remove a constant creep without the model, but needs a state
the sampled controller does not carry (the automaton's laws are functions of the
sample, the mode and the packed parameters).  Under edge sensing it would not reach
what a wrong drag model leaves either: the filter dead-reckons x with the same model
once the lead edge has left the sensors' view, the controller holds that estimate on
schedule, and an integrator on the estimated error cannot see the estimate's own error
(docs/benchmarks.md, "On-the-fly precision").
"""

from __future__ import annotations

import numpy as np

from sheetsteer.control.gains import GainParams
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.state import N_STATE, S


@jitable(refcount=False)
def creep_reference(ref, creep):
    """The reference as the wheels must give it: its x speed plus the creep [mm/s].

    ``ref`` is (x, x', x'', y, y', y'', phi, phi', phi'') (:func:`reference_at`);
    ``creep`` the steady creep s the wheels' surface leads the sheet by.  q1's outer
    loop, which reads the sheet's speed through the wheels, then tracks x' = x_ref'.
    ``creep`` = 0 returns the reference's values unchanged.
    """
    return (ref[0], ref[1] + creep, ref[2], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8])


def precision_on_the_fly(gains: GainParams, process_speed_mm_s: float) -> bool:
    """The precision law acts: ``fly_law = "precision"`` and an on-the-fly run."""
    return gains.fly_law == "precision" and process_speed_mm_s > 0.0


def fly_gains(g: GainParams) -> GainParams:
    """q1's and q2's gains scaled by ``fly_gain_scale`` (k x s, q x s^2, q_delta x s)."""
    return g.scaled(g.fly_gain_scale)


def steady_creep_mm_s(r_mm: float, b_mm: float, speed_mm_s: float, contact,
                      drag_ratio: float = 1.0) -> float:
    """The steady creep [mm/s]: the wheels' surface speed less the sheet's, on the fly.

    The compliant plant's force balance (:func:`~sheetsteer.model.compliance.compliant_solve`)
    with the sheet on course (y = phi = 0, steering zero) and both wheels at
    ``speed_mm_s`` / r, under ``contact`` (a :class:`~sheetsteer.model.compliance.ContactParams`;
    no slip fault) with its drag scaled by ``drag_ratio``.  In the linear creep range
    it is D / (2 c_long): 0.1 mm/s with the defaults.  0 for the rigid plant.

    Raises
    ------
    ArithmeticError
        If the balance does not converge (it does for every valid contact).
    """
    from sheetsteer.model.compliance import BALANCE_FAIL_RATIO, compliant_solve

    if contact.plant != "compliant" or not speed_mm_s > 0.0:
        return 0.0
    xs = np.zeros(N_STATE)
    xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = speed_mm_s / r_mm
    tw, s = np.full(3, np.nan), np.zeros(4)
    ratio = compliant_solve(xs, r_mm, b_mm, contact.creep_long_n_per_mm_s,
                            contact.creep_lat_n_per_mm_s, contact.friction_limit_n,
                            contact.friction_limit_n, contact.drag_n * drag_ratio,
                            contact.drag_rot_nmm_s, tw, s)
    if not ratio <= BALANCE_FAIL_RATIO:
        raise ArithmeticError(f"the steady creep's force balance did not converge ({ratio!r})")
    rigid = gen.sheet_twist(0.0, 0.0, 0.0, xs[S.THETA1_DOT], xs[S.THETA2_DOT], 0.0, 0.0,
                            r_mm, b_mm)
    return float(rigid[0] - tw[0])


def fly_terms(sc, gains: GainParams, on_plan: bool = False) -> tuple[GainParams, float]:
    """The gains and creep feedforward [mm/s] the automaton packs for scenario ``sc``.

    ``gains`` are the mode gains before the fly law; on a plan (``on_plan``) they are
    the plan's tracking gains, which stay (they are faster still).  Today's law, or
    rest to rest: ``gains`` and 0.
    """
    v = sc.reference.process_speed_mm_s
    if not precision_on_the_fly(sc.gains, v):
        return gains, 0.0
    if not on_plan:
        gains = fly_gains(gains)
    creep = steady_creep_mm_s(sc.mechanism.r_mm, sc.mechanism.b_mm, v, sc.contact,
                              sc.observer.obs_drag_ratio)
    return gains, creep


__all__ = ["creep_reference", "fly_gains", "fly_terms", "precision_on_the_fly",
           "steady_creep_mm_s"]
