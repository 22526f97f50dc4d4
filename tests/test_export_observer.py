"""The observer in C (export/cobserver.py): the EKF, the Luenberger observer, the acquisition
and the edge-fault monitor translated from their @jitable kernels by export/ctranslate.py.

Plumbing: the C update, fed each sample the raw readings the compiled loop's sensors made,
against the compiled loop's own estimates (sample by sample, over the observer kinds, the
rigid and compliant plants, a blackout, a stuck sensor, the speed interfaces and on the
fly).  Facts: the C scalar update against a hand-computed Kalman step, the C estimate within
its own covariance's bound of the true pose, and the translator refusing what it does not
know.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from typing import NamedTuple

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.engines.sensing import EdgeObserver
from sheetsteer.estimation import ekf, observer
from sheetsteer.estimation.acquisition import A_VIEW
from sheetsteer.estimation.params import ObserverArrays
from sheetsteer.export import cobserver, csource
from sheetsteer.export.ctranslate import (
    D,
    TranslationError,
    Translator,
    arr,
    grid,
    struct_type,
)
from sheetsteer.problem import Problem
from sheetsteer.sensing.edge_sensors import N_EDGE, EdgeReadings
from sheetsteer.sensing.measurement import noise_draws

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC", "-shared"]
T = 5e-4
PD = ctypes.POINTER(ctypes.c_double)


def _build(tmp_path, tr: Translator, name: str = "libobs.so") -> ctypes.CDLL:
    """The translation with the model's C as a shared library (strict warnings: errors)."""
    (tmp_path / csource.MODEL_H).write_text(csource.model_header(tr.vector_sizes))
    (tmp_path / csource.MODEL_C).write_text(csource.model_source())
    (tmp_path / cobserver.OBSERVER_C).write_text(cobserver.observer_source(tr))
    lib = tmp_path / name
    proc = subprocess.run([CC, *STRICT, str(tmp_path / cobserver.OBSERVER_C),
                           str(tmp_path / csource.MODEL_C), "-o", str(lib), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[:3000]
    return ctypes.CDLL(str(lib))


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(PD)


def _copy(ob: ObserverArrays) -> ObserverArrays:
    return ObserverArrays(*[EdgeReadings(*[np.array(x, dtype=float) for x in f])
                            if isinstance(f, tuple) else np.array(f, dtype=float) for f in ob])


class CObserver:
    """The C observer of one run, fed the raw readings the run's sensors made."""

    def __init__(self, tmp_path, sc) -> None:
        self.sc = sc
        self.res = simulate(sc)
        pb = Problem.from_scenario(sc)
        n = len(self.res.samples)
        self.obs = EdgeObserver(pb, T, n, noise_draws(sc.sensors, n))
        run = self.obs.run
        self.ob = _copy(run.arrays)  # the simulated sensors' arrays (readings made here)
        self.oc = _copy(run.arrays)  # the C observer's
        tr = cobserver.translate_observer(run.ep, run.op, run.arrays, len(self.obs.ap))
        self.lib = _build(tmp_path, tr)
        self.lib.ss_observe.argtypes = [ctypes.c_double] * 3 + [PD, ctypes.c_void_p,
                                                                ctypes.c_void_p, PD,
                                                                ctypes.c_void_p]
        self.c_ob = cobserver.ctypes_value(self.oc, struct_type(run.arrays))
        self.c_ep = cobserver.ctypes_value(run.ep, struct_type(run.ep))
        self.c_op = cobserver.ctypes_value(run.op, struct_type(run.op))
        self.ap = np.array(self.obs.ap, dtype=float)

    def run(self, n: int | None = None):
        """Step the C observer over the run's samples; yields (k, C estimate, its P)."""
        from sheetsteer.jit import Jit

        readings = Jit()(observer.sample_readings)
        run, res = self.obs.run, self.res
        truth = res.estimates["truth_state"]
        n = len(res.samples) if n is None else min(n, len(res.samples))
        t_prev, x_prev = 0.0, np.zeros_like(truth[0])
        for k in range(n):
            t = float(res.samples[k, 0])
            x = np.ascontiguousarray(truth[k])
            readings(k, t_prev, t, x_prev, x, run.edge_noise[k], self.obs.state_noise[k],
                     run.ep, run.op, self.ob)
            for f in EdgeReadings._fields:  # the raw readings into the C observer's arrays
                getattr(self.oc.readings, f)[:] = getattr(self.ob.readings, f)
            self.oc.enc[:] = self.ob.enc
            self.oc.acq[A_VIEW:A_VIEW + N_EDGE] = self.ob.acq[A_VIEW:A_VIEW + N_EDGE]
            u = np.ascontiguousarray(res.samples[k - 1, 9:13] if k > 0 else np.zeros(4))
            self.lib.ss_observe(float(k), t_prev, t, _ptr(u), ctypes.byref(self.c_ep),
                                ctypes.byref(self.c_op), _ptr(self.ap), ctypes.byref(self.c_ob))
            yield k, self.oc.xh, self.oc.p
            t_prev, x_prev = t, x


def _agree(tmp_path, sc, n=None) -> CObserver:
    """The C estimate equals the compiled loop's at every sample: 1e-9 mm and 1e-9 deg."""
    c = CObserver(tmp_path, sc)
    est = c.res.estimates["estimate"]
    worst_pos = worst_phi = 0.0
    for k, xh, _ in c.run(n):
        worst_pos = max(worst_pos, float(np.max(np.abs(xh[:2] - est[k, :2]))))
        worst_phi = max(worst_phi, math.degrees(abs(xh[2] - est[k, 2])))
    assert worst_pos <= 1e-9 and worst_phi <= 1e-9, (worst_pos, worst_phi)
    return c


EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
CASES = {
    "ekf": dict(),
    "luenberger": dict(observer="luenberger"),
    "window": dict(encoder_speed="window"),
    "edge_timing": dict(encoder_speed="edge_timing", obs_raw_speed=True),
    "blackout": dict(sheet_sensor_blackout_at_s=0.1, sheet_sensor_blackout_for_s=0.05),
    "stuck": dict(edge_fault_sensor=2, edge_fault="stuck", edge_fault_at_s=0.1,
                  edge_fault_for_s=0.2),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_c_observer_follows_the_compiled_loop_on_the_paper_case(tmp_path, case):
    """The first 0.4 s of the paper case (the acquisition, the start of the maneuver; the
    blackout and the fault inside it)."""
    _agree(tmp_path, paper_scenario(t_end_s=0.4, **EDGES, **CASES[case]))


def test_the_c_observer_follows_the_compiled_loop_on_the_compliant_plant(tmp_path):
    _agree(tmp_path, paper_scenario(t_end_s=0.3, plant="compliant", **EDGES))


def test_the_c_observer_follows_the_compiled_loop_on_the_fly(tmp_path):
    _agree(tmp_path, on_the_fly_scenario(t_end_s=0.3, **EDGES))


@pytest.mark.slow
@pytest.mark.parametrize("kw", [dict(), dict(observer="luenberger"), dict(plant="compliant"),
                                dict(edge_fault_sensor=3, edge_fault="stuck",
                                     edge_fault_at_s=0.5, edge_fault_for_s=0.5)])
def test_the_c_observer_follows_the_compiled_loop_over_a_sheet(tmp_path, kw):
    _agree(tmp_path, paper_scenario(t_end_s=3.0, **EDGES, **kw))


def test_the_c_estimate_lies_within_its_covariance_of_the_truth(tmp_path):
    """An independent fact: once the acquisition has handed over, the C estimate's pose
    error is within 5 of its own sigmas at every sample of the run (the observer's
    designed consistency)."""
    c = CObserver(tmp_path, paper_scenario(t_end_s=0.3, **EDGES))
    truth = c.res.estimates["truth_state"]
    worst = 0.0
    for k, xh, p in c.run():
        if k < 20:
            continue
        for i in range(3):
            worst = max(worst, abs(xh[i] - truth[k, i]) / math.sqrt(p[i, i]))
    assert 0.0 < worst < 5.0


def test_the_c_scalar_update_is_the_hand_computed_kalman_step(tmp_path):
    """P = [[4, 1], [1, 9]], H = [1, 0], R = 1, innovation 2: S = 5, K = (0.8, 0.2),
    x += (1.6, 0.4), P - K S K^T = [[0.8, 0.2], [0.2, 8.8]], NIS = 0.8."""
    tr = Translator(prefix="ss_o_")
    f = tr.function(ekf.scalar_update, [arr(2), grid(2, 2), arr(2), D, D, D, arr(2)])
    f.name, f.private = "scalar_update", False
    lib = _build(tmp_path, tr)
    lib.scalar_update.restype = ctypes.c_double
    lib.scalar_update.argtypes = [PD, PD, PD, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                  PD]
    xh, p, h, ph = np.zeros(2), np.array([[4.0, 1.0], [1.0, 9.0]]), np.array([1.0, 0.0]), \
        np.zeros(2)
    nis = lib.scalar_update(_ptr(xh), _ptr(p), _ptr(h), 2.0, 1.0, 0.0, _ptr(ph))
    assert nis == pytest.approx(0.8, abs=1e-15)
    np.testing.assert_allclose(xh, [1.6, 0.4], atol=1e-15)
    np.testing.assert_allclose(p, [[0.8, 0.2], [0.2, 8.8]], atol=1e-14)
    # gated: an innovation of 4 sqrt(S) (S = 0.8 + 1), NIS 16 > 1.5^2, leaves x and P
    nis = lib.scalar_update(_ptr(xh), _ptr(p), _ptr(h), 4.0 * math.sqrt(0.8 + 1.0),
                            1.0, 1.5, _ptr(ph))
    assert nis == -1.0
    np.testing.assert_allclose(xh, [1.6, 0.4], atol=1e-15)


# --- the translator's subset: what it refuses ------------------------------------------------
def _while(a):
    while a[0] > 0.0:
        a[0] -= 1.0


def _stepped_slice(a):
    b = a[0:4:2]
    return b[0]


def _moving_slice(a, n):
    b = a[0:n]
    return b[0]


def _three_indices(g):
    return g[0, 0, 0]


def _column(g):
    c = g[:, 0]
    return c[0]


def _chained_tuple(a):
    x, y = z = a[0], a[1]
    return x + y + z[0]


def _no_field(op):
    return op.no_such_field


def _past_the_end(a):
    b = a[2:9]
    return b[0]


@pytest.mark.parametrize("fn, types, what", [
    (_while, [arr(2)], "unsupported statement While"),
    (_stepped_slice, [arr(4)], "a slice with a step"),
    (_moving_slice, [arr(4), D], "a slice of non-constant bounds"),
    (_three_indices, [grid(2, 2)], "more than two indices"),
    (_column, [grid(2, 2)], "a column of a 2-D array"),
    (_chained_tuple, [arr(2)], "chained assignment to a tuple"),
    (_past_the_end, [arr(4)], "a slice 2:9 of an axis of 4"),
])
def test_the_translator_refuses_what_it_does_not_know(fn, types, what):
    with pytest.raises(TranslationError, match=what):
        Translator().function(fn, types)


class _Params(NamedTuple):
    a: float
    b: float


class _Named(NamedTuple):
    name: str


def test_the_translator_refuses_an_unknown_field_and_a_field_without_a_c_form():
    with pytest.raises(TranslationError, match="has no field no_such_field"):
        Translator().function(_no_field, [struct_type(_Params(1.0, 2.0))])
    with pytest.raises(TranslationError, match="a field of type str has no C form"):
        struct_type(_Named("text"))
