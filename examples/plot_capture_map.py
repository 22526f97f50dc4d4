r"""
A capture map
=============

A sweep runs many maneuvers from seeded initial errors in the core box
(:math:`|x_0| \le 20` mm, :math:`|y_0| \le 10` mm, :math:`|\varphi_0| \le 5°`) and keeps
one row of metrics per run. The capture map shows which converged, coloured by the time
they took. ``sheetsteer sweep`` draws the same map beside its table.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from sheetsteer.studies.sweep import sweep

with tempfile.TemporaryDirectory() as tmp:
    res = sweep(80, seed=1, out=Path(tmp) / "box.parquet", workers=0)
table = res.table
print(f"{res.n_runs} runs, yield {res.summary['yield']:.0%}")

# %%
# Converged runs are dots coloured by their convergence time; a run that did not
# converge would be a red cross.
y0 = table.column("y0_mm").to_numpy()
phi0 = table.column("phi0_deg").to_numpy()
conv = table.column("converged").to_numpy(zero_copy_only=False).astype(bool)
tc = table.column("t_converged_s").to_numpy(zero_copy_only=False).astype(float)
fig, ax = plt.subplots(figsize=(6.5, 4.5))
dots = ax.scatter(y0[conv], phi0[conv], c=tc[conv], cmap="viridis", s=18)
if (~conv).any():
    ax.scatter(y0[~conv], phi0[~conv], marker="x", c="red", s=30, label="not converged")
    ax.legend()
fig.colorbar(dots, ax=ax, label="t_converged [s]")
ax.set_xlabel("y0 [mm]")
ax.set_ylabel("φ0 [deg]")
ax.set_title(f"Capture map: {conv.sum()}/{len(conv)} converged")
ax.grid(alpha=0.3)
