"""Tests written against the survivors of the planning package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: a box's node offsets
by hand, the package's public names and their home modules, the planner's cost records."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from sheetsteer.planning import library
from sheetsteer.scenario import paper_scenario

pytest.importorskip("casadi")

#: x0 in [4, 8] mm, y0 in [2, 4] mm, phi0 in [1, 3] deg: the first node is (4, 2, 1)
BOX = library.Box((4.0, 8.0), (2.0, 4.0), (1.0, 3.0), (2, 2, 3))
REASON = "no maneuver found (IPOPT: Infeasible_Problem_Detected) from a start too far " \
         "for the budget"  # 83 characters


def test_the_progress_line_names_the_nodes_offsets_and_cuts_a_reason_at_60(tmp_path,
                                                                             monkeypatch):
    # the planner replaced by a stand-in that fails the first node and passes the others
    # (its own records are not what this test is about: the line's text is)
    def fake_node(sc, box, dx, dy, dphi):
        if (dx, dy, dphi) == (4.0, 2.0, 1.0):
            return False, 0.0, np.zeros((library.N_INTERVALS, 4)), REASON
        return True, 0.25, np.zeros((library.N_INTERVALS, 4)), "Solve_Succeeded"

    monkeypatch.setattr(library, "solve_node", fake_node)
    lines = []
    library.build(paper_scenario(t_end_s=0.5), BOX, folder=tmp_path, progress=lines.append)
    assert len(lines) == 1 + BOX.n_nodes  # the header, then one line a node
    first = lines[1]
    # by hand: the first node of the box is its low corner (4 mm, 2 mm, 1 deg)
    assert first.startswith(f"  node 1/{BOX.n_nodes} (+4.00 mm, +2.00 mm, +1.00 deg): ")
    assert f"no plan ({REASON[:60]})" in first and REASON[:61] not in first
    # the last node is the high corner (8 mm, 4 mm, 3 deg), solved in 0.25 s
    assert lines[-1].startswith(f"  node {BOX.n_nodes}/{BOX.n_nodes} "
                                "(+8.00 mm, +4.00 mm, +3.00 deg): T = 0.2500 s")


def test_a_worker_task_solves_its_node_in_its_box(monkeypatch):
    calls = []

    def fake_node(*args):
        calls.append(args)
        return "record"

    monkeypatch.setattr(library, "solve_node", fake_node)
    sc = paper_scenario()
    assert library._solve_task((sc, BOX, (1, 0, 2), (8.0, 2.0, 3.0))) == ((1, 0, 2), "record")
    assert calls == [(sc, BOX, 8.0, 2.0, 3.0)]


def test_every_public_name_of_planning_is_its_home_modules_object():
    planning = importlib.import_module("sheetsteer.planning")
    homes = {"Objective": "optimal", "PlanInfeasible": "optimal", "check_request": "optimal",
             "plan": "optimal", "PLAN_COLUMNS": "result", "Plan": "result"}
    assert sorted(planning.__all__) == sorted(homes)
    for name, home in homes.items():
        module = importlib.import_module(f"sheetsteer.planning.{home}")
        assert getattr(planning, name) is getattr(module, name)
    with pytest.raises(AttributeError, match="has no attribute 'nothing_here'"):
        planning.nothing_here  # noqa: B018


def test_a_plan_reports_its_transcriptions_build_time_once():
    from sheetsteer.planning import optimal

    optimal.transcription.cache_clear()  # the next plan builds its NLP
    first = optimal.plan(paper_scenario(), n_intervals=12)
    again = optimal.plan(paper_scenario(), n_intervals=12)
    assert first.build_time_s > 0.0  # the NLP was built for it
    assert again.build_time_s == 0.0  # and served from the cache


def test_a_failure_names_as_limiting_only_the_variables_on_their_bounds(monkeypatch):
    from sheetsteer.planning import optimal

    seen = []
    real = optimal._failure_message
    monkeypatch.setattr(optimal, "_failure_message",
                        lambda *args: seen.append(args) or real(*args))
    with pytest.raises(optimal.PlanInfeasible):
        optimal.plan(paper_scenario(), t_max_s=0.05)
    tr, sc, w, p, lbx, ubx, lbg, ubg, lam_x, status, t_max, budget = seen[0]
    lay = tr.layout
    # an iterate made by hand: T on its upper bound (the only multiplier), every wheel
    # speed, steering angle, acceleration and steering rate halfway between its lower
    # bound and the middle (0.5 from -1, 1.5 from +1, in the NLP's scaled units), the
    # skews at zero: the one limit on its bound is the time budget
    w, lam = w.copy(), np.zeros_like(lam_x)
    free = lbx < ubx
    for block in (lay.wheels, lay.inputs):
        idx = np.asarray(block).ravel()
        idx = idx[free[idx]]
        w[idx] = lbx[idx] + 0.5
    for block in (lay.pose[2], lay.pose_inner[2]):
        idx = np.asarray(block).ravel()
        w[idx[free[idx]]] = 0.0
    w[lay.t], lam[lay.t] = ubx[lay.t], 1.0
    text = real(tr, sc, w, p, lbx, ubx, lbg, ubg, lam, status, t_max, budget)
    assert text.endswith("; limiting: the time budget T <= t_max_s = 0.05 s"), text
