"""
The paper scenario
==================

The paper's §5 maneuver: a sheet at rest 10 mm behind, 10 mm beside and 4° skewed from
its target is brought to rest on it by the four-mode automaton, on the fast engine.
The figures are the paper's Fig. 5 (the path, coloured by mode) and Fig. 6 (x, y and φ
against time, with the active mode shaded).
"""

from sheetsteer import paper_scenario, simulate
from sheetsteer.plots import plot_path, plot_position

sc = paper_scenario(t_end_s=6.0)  # the paper's run converges at 4.24 s
res = simulate(sc)

s = res.summary()
print(f"converged: {s['converged']} at t = {s['t_converged_s']:.3f} s")
print("modes:", " ".join(m for m, _, _ in res.mode_intervals()))

# %%
# The path of the sheet's reference point, coloured by mode, and the sheet at five
# instants over the two nips.
plot_path(res)

# %%
# x, y and φ against time. q3 spins the wheels up, q1 linearizes, q2 takes each
# reversal, and q4 makes the final approach.
plot_position(res)
