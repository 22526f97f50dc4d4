"""
Export to C and FMU, with a replay
==================================

The sampled controller leaves Python as C99. The exported library is compiled with the
system's C compiler, and its ``replay`` program is fed the measurements a sampled run
recorded (``samples.csv``): it must issue the same commands. Then the closed loop is
built as an FMI 3.0 FMU and simulated in FMPy beside the compiled sampled loop. Needs
``cc`` and ``pip install 'sheetsteer[fmu]'``.
"""

import csv
import io
import subprocess
import tempfile
from pathlib import Path

import fmpy
import matplotlib.pyplot as plt
import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.export.c import write_c
from sheetsteer.export.fmu import write_fmu
from sheetsteer.problem import Problem

sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, t_end_s=2.0)
res = simulate(sc)


def columns(text: str) -> dict[str, np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    return {name: np.array([r[i] for r in rows[1:]]) for i, name in enumerate(rows[0])}


tmp = Path(tempfile.mkdtemp())
(tmp / "samples.csv").write_text(res.samples_csv())
write_c(Problem.from_scenario(sc), tmp / "ctl")
subprocess.run(["cc", "-std=c99", "-O2", *map(str, sorted((tmp / "ctl").glob("*.c"))), "-lm",
                "-o", str(tmp / "replay")], check=True)
# the C begins the sheet from the first recorded (noisy) measurement, as the simulation did
replayed = subprocess.run([str(tmp / "replay"), str(tmp / "samples.csv")], check=True,
                          capture_output=True, text=True).stdout
py, c = columns(res.samples_csv()), columns(replayed)
same_modes = np.array_equal(py["mode"], c["mode"])
cmd = [k for k in py if k.startswith("cmd_")]
rel = max(np.max(np.abs(c[k].astype(float) - py[k].astype(float))
                 / np.maximum(np.abs(py[k].astype(float)), 1e-3)) for k in cmd)
print(f"C replay: same mode at every sample: {same_modes}; "
      f"largest command difference {rel:.1e} (relative)")

# %%
# The C controller's commands against those of the run it replays.
t = py["t_s"].astype(float)
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(t, py["cmd_phi1_dot_deg_s"].astype(float), lw=2.5, alpha=0.5, label="Python run")
ax.plot(t, c["cmd_phi1_dot_deg_s"].astype(float), lw=0.8, label="C replay")
ax.set_xlabel("t [s]")
ax.set_ylabel("φ̇1 command [deg/s]")
ax.legend()
ax.grid(alpha=0.3)

# %%
# The closed loop as an FMU (rigid plant, the same noise law but its own generator),
# simulated in FMPy, beside the compiled sampled loop.
quiet = sc.with_params(sensor_noise=False)
fmu = write_fmu(Problem.from_scenario(quiet), "closed-loop", tmp / "loop.fmu")
r = fmpy.simulate_fmu(str(fmu), output=["x_mm", "y_mm", "phi_deg", "mode"])
ref = simulate(quiet).table()
gap = max(abs(r["x_mm"][-1] - ref["x_mm"][-1]), abs(r["y_mm"][-1] - ref["y_mm"][-1]))
print(f"FMU against simulate at t = {r['time'][-1]:.1f} s: pose {gap:.1e} mm apart")
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(ref["t_s"], ref["y_mm"], lw=2.5, alpha=0.5, label="simulate (2 kHz)")
ax.plot(r["time"], r["y_mm"], lw=0.8, label="FMU in FMPy")
ax.set_xlabel("t [s]")
ax.set_ylabel("y [mm]")
ax.legend()
ax.grid(alpha=0.3)
