"""The C model module (export/csource.py): the SymPy-printed functions and the plant kernels.

Plumbing (the C against the Python it is generated from, at random points,
including the plant kernels that no replay exercises), paired with facts:
a wheel at its speed limit gets no more acceleration, the steering stops
hold, and the no-slip kinematics of a pure rotation.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from sheetsteer.export import csource
from sheetsteer.model import _generated as gen
from sheetsteer.model import actuators, numeric
from sheetsteer.model import symbolic as s
from sheetsteer.model.actuators import ActuatorParams, pack_actuators
from sheetsteer.model.state import N_STATE, S

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
N_POINTS = 40


def _c_array(name: str, a: np.ndarray) -> str:
    return (f"static const double {name}[{a.size}] = {{"
            + ", ".join(repr(float(v)) for v in a.ravel()) + "};\n")


#: columns of a point: the longest argument list of a generated function
N_COLS = max(len(s.SPECIAL_ARGS.get(name, s.ARGS)) for name in s.generated_expressions())


def _points(rng) -> np.ndarray:
    """Random (x, y, phi, th1', th2', phi1, phi2, r, b) over and beyond the working range,
    then random columns up to N_COLS (the ``*_trig`` functions take ten arguments)."""
    lo = np.array([-30, -20, -0.5, -100, -100, -0.6, -0.6, 5, 20] + [20] * (N_COLS - 9))
    hi = np.array([30, 20, 0.5, 100, 100, 0.6, 0.6, 20, 80] + [80] * (N_COLS - 9))
    return lo + (hi - lo) * rng.random((N_POINTS, N_COLS))


def _harness(args: np.ndarray, z: np.ndarray, u_cmd: np.ndarray, ap: np.ndarray) -> str:
    names = list(s.generated_expressions())
    calls = []
    for name in names:
        n_args = len(s.SPECIAL_ARGS.get(name, s.ARGS))
        rows, cols = gen.SHAPES[name]
        a = ", ".join(f"A[{N_COLS} * k + {i}]" for i in range(n_args))
        calls.append(f"    {{ ss_v{rows * cols} v = ss_gen_{name}({a}); int i;\n"
                     f'      printf("{name}"); for (i = 0; i < {rows * cols}; ++i) '
                     f'printf(" %.17g", v.v[i]); printf("\\n"); }}')
    body = "\n".join(calls)
    return f"""#include <stdio.h>
#include "sheetsteer_model.h"
{_c_array("A", args)}{_c_array("Z", z)}{_c_array("U", u_cmd)}{_c_array("AP", ap)}
static void show(const char *what, const double *v, int n)
{{ int i; printf("%s", what); for (i = 0; i < n; ++i) printf(" %.17g", v[i]); printf("\\n"); }}
int main(void)
{{
    int k, i;
    for (k = 0; k < {N_POINTS}; ++k) {{
{body}
    }}
    for (k = 0; k < {N_POINTS}; ++k) {{
        double z[SS_N_STATE + 4], u_cmd[4], ap[SS_N_ACT], u[4], dua[4], dx[SS_N_STATE];
        double sat[4] = {{0, 0, 0, 0}};
        ss_v3 tw;
        for (i = 0; i < SS_N_STATE + 4; ++i) z[i] = Z[(SS_N_STATE + 4) * k + i];
        for (i = 0; i < 4; ++i) u_cmd[i] = U[4 * k + i];
        for (i = 0; i < SS_N_ACT; ++i) ap[i] = AP[i];
        ss_actuator_rates(z, u_cmd, ap, u, dua);
        show("u", u, 4); show("dua", dua, 4);
        tw = ss_rigid_twist(z, 10.0, 50.0);
        ss_plant_rates_into(z, u, tw, dx);
        show("dx", dx, SS_N_STATE);
        ss_add_saturated(u_cmd, z, ap, 0.5e-3, sat);
        show("sat", sat, 4);
        ss_apply_stops(z, ap);
        show("stops", z, SS_N_STATE + 4);
    }}
    return 0;
}}
"""


def _run(tmp_path, args, z, u_cmd, ap) -> dict[str, list[np.ndarray]]:
    (tmp_path / csource.MODEL_H).write_text(csource.model_header())
    (tmp_path / csource.MODEL_C).write_text(csource.model_source())
    (tmp_path / "main.c").write_text(_harness(args, z, u_cmd, ap))
    exe = tmp_path / "check"
    proc = subprocess.run([CC, *STRICT, str(tmp_path / csource.MODEL_C), str(tmp_path / "main.c"),
                           "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out: dict[str, list[np.ndarray]] = {}
    for line in subprocess.run([str(exe)], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        name, *vals = line.split()
        out.setdefault(name, []).append(np.array([float(v) for v in vals]))
    return out


def _inputs(rng):
    args = _points(rng)
    z = np.zeros((N_POINTS, N_STATE + 4))
    z[:, :N_STATE] = rng.normal(0.0, 1.0, (N_POINTS, N_STATE)) * [10, 5, 0.1, 1, 1, 150, 150,
                                                                    0.7, 0.7]
    z[:, N_STATE:] = rng.normal(0.0, 3000.0, (N_POINTS, 4))
    z[0, S.THETA1_DOT] = 100.0  # at the speed limit, commanded further
    z[1, S.PHI1] = -np.radians(30.0)  # at the steering stop, commanded further
    z[1, N_STATE + 2] = -5.0  # ... and its lagged rate pushing into the stop
    z[2, :N_STATE] = [0.0, 0.0, 0.0, 0.0, 0.0, 3.0, -3.0, 0.0, 0.0]  # turning on the spot
    u_cmd = rng.normal(0.0, 3000.0, (N_POINTS, 4))
    u_cmd[0, 0] = 100.0
    u_cmd[1, 2] = -1.0
    ap = np.array(pack_actuators(ActuatorParams(wheel_lag_s=0.0, steer_lag_s=0.004)))
    return args, z, u_cmd, ap


def test_c_model_and_plant_equal_their_python_sources(tmp_path):
    args, z, u_cmd, ap = _inputs(np.random.default_rng(5))
    out = _run(tmp_path, args, z, u_cmd, ap)
    for name in s.generated_expressions():
        n_args = len(s.SPECIAL_ARGS.get(name, s.ARGS))
        for k in range(N_POINTS):
            want = np.array(getattr(gen, name)(*args[k, :n_args]))
            np.testing.assert_allclose(out[name][k], want, rtol=1e-13, atol=1e-12,
                                       err_msg=name)
    for k in range(N_POINTS):
        zk = z[k].copy()
        u, dua, dx = np.zeros(4), np.zeros(4), np.zeros(N_STATE)
        actuators.actuator_rates(zk, u_cmd[k], ap, u, dua)
        numeric.plant_rates_into(zk, u, actuators.rigid_twist(zk, 10.0, 50.0), dx)
        sat = np.zeros(4)
        actuators.add_saturated(u_cmd[k], zk, ap, 0.5e-3, sat)
        actuators.apply_stops(zk, ap)
        for name, want in (("u", u), ("dua", dua), ("dx", dx), ("sat", sat), ("stops", zk)):
            np.testing.assert_allclose(out[name][k], want, rtol=1e-14, atol=1e-12, err_msg=name)


def test_c_plant_meets_the_limits_and_the_kinematics(tmp_path):
    args, z, u_cmd, ap = _inputs(np.random.default_rng(6))
    out = _run(tmp_path, args, z, u_cmd, ap)
    # a wheel at its speed limit, pushed further, gets no acceleration; the other wheel's
    # command is clamped to the acceleration limit
    assert out["u"][0][0] == 0.0
    assert abs(out["u"][0][1]) <= ap[actuators.A_ACCEL]
    # the steering at its stop, pushed further, does not move
    assert out["u"][1][2] == 0.0 and out["sat"][1][0] == 0.5e-3
    # the stops: every steering angle within +-30 deg, every wheel within +-100 rad/s
    stops = np.array(out["stops"])
    assert np.abs(stops[:, [S.PHI1, S.PHI2]]).max() <= np.radians(30.0) + 1e-15
    assert np.abs(stops[:, [S.THETA1_DOT, S.THETA2_DOT]]).max() <= 100.0
    # the lag: du/dt = (wanted - actual) / lag for the steering (4 ms), none for the wheels
    for k in range(N_POINTS):
        assert out["dua"][k][0] == out["dua"][k][1] == 0.0
    # pure rotation (wheels opposite at 3 rad/s, straight, the sheet centred): the
    # nips move the sheet at +-30 mm/s, so phi' = -(30 + 30) / (2 b) = -0.6 rad/s, x' = y' = 0
    np.testing.assert_allclose(out["dx"][2][:3], [0.0, 0.0, -0.6], rtol=1e-15, atol=1e-15)
    assert list(out["dx"][2][3:5]) == [3.0, -3.0]  # the wheel angles integrate the speeds
