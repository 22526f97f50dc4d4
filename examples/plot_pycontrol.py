"""
python-control: linearization
=============================

Each mode's closed loop is a python-control ``NonlinearIOSystem`` with the engines'
own law and plant kernels. Linearized at rest on the target, q4's poles are the designed
ones: a double pole at −8/s on the approach, the turn's pair, and the steering servo
twice; y alone has a pole at 0 (at rest there is no lateral authority). Needs
``pip install 'sheetsteer[control]'``.
"""

import control
import matplotlib.pyplot as plt
import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.export import control_system
from sheetsteer.export.pycontrol import STATES, target_state

sc = paper_scenario(t_end_s=1.0)
lin = control.linearize(control_system(sc, "q4"), target_state(sc))
poles = np.sort_complex(lin.poles())
print("q4 poles at rest on the target [1/s]:", np.round(poles.real, 2))

# %%
# The poles in the complex plane.
fig, ax = plt.subplots(figsize=(6, 2.5))
ax.plot(poles.real, poles.imag, "x", ms=10, mew=2)
ax.axvline(0, color="k", lw=0.6)
ax.set_xlabel("Re [1/s]")
ax.set_ylabel("Im [1/s]")
ax.set_title("q4 linearized at the target")
ax.grid(alpha=0.3)

# %%
# From the state where the paper run enters q1, python-control integrates the q1
# system over the segment; it follows the fast engine.
tab = simulate(sc).table()
seg = tab["j"] == 1
resp = control.input_output_response(control_system(sc, "q1"), tab["t_s"][seg], 0,
                                     [tab[c][seg][0] for c in STATES],
                                     solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
gap = np.max(np.abs(resp.states[0] - tab["x_mm"][seg]))
print(f"q1 segment: python-control against the fast engine, largest x gap {gap:.1e} mm")
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(tab["t_s"][seg], tab["x_mm"][seg], lw=2.5, alpha=0.5, label="fast engine")
ax.plot(resp.time, resp.states[0], lw=0.8, label="python-control")
ax.set_xlabel("t [s]")
ax.set_ylabel("x [mm]")
ax.legend()
ax.grid(alpha=0.3)
