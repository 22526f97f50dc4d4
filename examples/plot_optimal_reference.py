"""
The time-optimal reference
==========================

The same maneuver tracking the time-optimal plan (``reference = "optimal"``): the
planner solves for the fastest maneuver under the actuator limits, and the automaton
tracks a copy slowed to 85 % of them. The run is within every final limit a little
after the plan's T*, some 35 times sooner than on the paper's sinusoid.
"""

import matplotlib.pyplot as plt

from sheetsteer import paper_scenario, simulate
from sheetsteer.plots import plot_position

sc = paper_scenario(reference="optimal", t_end_s=0.3)
res = simulate(sc)
s = res.summary()
print(f"T* = {s['t_optimal_s']:.4f} s, converged at {s['t_converged_s']:.4f} s "
      f"= {s['optimality']:.3f} T*")

# %%
# The tracked maneuver: x, y and φ against time, with the plan dashed.
plot_position(res)

# %%
# The steering the plan asks for and what the nips did.
tab = res.table()
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(tab["t_s"], tab["phi1_deg"], label="φ1")
ax.plot(tab["t_s"], tab["phi2_deg"], label="φ2")
ax.axvline(s["t_optimal_s"], color="k", lw=0.8, ls=":", label="T*")
ax.set_xlabel("t [s]")
ax.set_ylabel("steering [deg]")
ax.legend()
ax.grid(alpha=0.3)
