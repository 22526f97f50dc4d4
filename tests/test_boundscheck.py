"""The compiled engines index their buffers in bounds (numba checks no lengths).

numba compiles array indexing without bounds checks, so a buffer one element
short is written past its end silently: in an earlier session a warm-start
buffer of 8 where the force balance used 11 corrupted the heap ("double free or
corruption" at exit).  ``NUMBA_BOUNDSCHECK=1`` turns every such access into an
IndexError.  This test compiles every engine afresh with it (an empty cache
folder, so no unchecked machine code is reused) in a child process and runs
the core engine, the compiled sampled loop on both plants with ideal and edge
sensing (both observer kinds), on the fly, and the Python sampled loop (which calls
the same compiled kernels); each must finish, and bounds checks may change the result by
rounding only (they change what LLVM vectorizes: 2e-13 seen on the Python loop,
0 on the compiled ones).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

RUNS = r"""
import json
from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
out = {"core": simulate(paper_scenario(), engine="fast").x[-1].tolist()}
for plant in ("rigid", "compliant"):
    for sensing in ("ideal", "edges"):
        sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, plant=plant,
                            sensing=sensing)
        out[f"{plant}-{sensing}"] = simulate(sc, engine="fast").x[-1].tolist()
for plant, speed in (("rigid", "window"), ("compliant", "counts")):  # the second observer
    sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, plant=plant,
                        sensing="edges", observer="luenberger", encoder_speed=speed)
    out[f"{plant}-luenberger-{speed}"] = simulate(sc, engine="fast").x[-1].tolist()
sc = on_the_fly_scenario(control_rate_hz=2000.0, sensor_noise=True, plant="compliant",
                         sensing="edges")
out["on-the-fly"] = simulate(sc, engine="fast").x[-1].tolist()
sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, plant="compliant",
                    sensing="edges", t_end_s=1.0)
out["reference"] = simulate(sc, engine="reference").x[-1].tolist()
print(json.dumps(out))
"""


def run(env_extra: dict[str, str]) -> dict[str, list[float]]:
    env = {**os.environ, **env_extra}
    proc = subprocess.run([sys.executable, "-c", RUNS], env=env, capture_output=True,
                          text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_compiled_engines_stay_in_bounds(tmp_path):
    checked = run({"NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    plain = run({})
    assert checked.keys() == plain.keys()
    for key, final in plain.items():
        np.testing.assert_allclose(checked[key], final, rtol=1e-11, atol=1e-11, err_msg=key)
