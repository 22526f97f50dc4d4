"""
A robustness study
==================

For each level of one factor, a seeded sweep of the core box runs on the realistic
loop (2 kHz, sensor noise, compliant nips), with only that factor changed from the base;
the study reports the yield, the fraction of runs within spec. Here: the steering rate
limit, from a fast servo down to a slow one, with a handful of runs per level (the
command, ``sheetsteer robustness``, runs 10 per level by default).
"""

import tempfile

import matplotlib.pyplot as plt

from sheetsteer.studies.robustness import robustness_study

with tempfile.TemporaryDirectory() as tmp:
    study = robustness_study({"steer_rate_limit_deg_s": [600.0, 50.0]}, n=4, seed=0,
                             base={"t_end_s": 8.0}, out_dir=tmp, workers=0)
for r in study["rows"]:
    print(f"{r['factor']} = {r['level']:g}: yield {r['yield']:.0%} of {r['n_runs']} runs")

# %%
# The yield at each level.
rows = study["rows"]
fig, ax = plt.subplots(figsize=(5, 3.5))
ax.bar([f"{r['level']:g}" for r in rows], [100 * r["yield"] for r in rows], color="#1f4e9c")
ax.set_xlabel("steer_rate_limit_deg_s [deg/s]")
ax.set_ylabel("yield [%]")
ax.set_ylim(0, 105)
ax.grid(alpha=0.3, axis="y")
