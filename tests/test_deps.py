"""A dependency that fails to import is named, never taken as "no result" (issue 17)."""

from __future__ import annotations

import sys

import pytest

from sheetsteer import paper_scenario
from sheetsteer.deps import MissingDependency, require
from sheetsteer.planning import cache


def test_require_names_the_module_the_purpose_and_the_install_command():
    with pytest.raises(MissingDependency, match=r"^the planner needs no_such_mod_q, which "
                       r"failed to import \(No module named 'no_such_mod_q'\): pip install q$"):
        require("no_such_mod_q", "the planner", "pip install q")
    assert issubclass(MissingDependency, ImportError)


@pytest.fixture
def no_casadi(monkeypatch):
    """CasADi as a broken install: importing it raises ImportError."""
    monkeypatch.setitem(sys.modules, "casadi", None)
    monkeypatch.setattr(cache, "_PLANS", {})


def test_a_planner_without_casadi_raises_missing_dependency_not_no_plan(no_casadi):
    with pytest.raises(MissingDependency, match="casadi.*pip install 'casadi>=3.6'"):
        cache.plan_of(paper_scenario())


def test_the_optimality_of_a_run_does_not_hide_a_missing_planner(no_casadi):
    from sheetsteer import simulate

    res = simulate(paper_scenario(t_end_s=0.5))
    with pytest.raises(MissingDependency):
        res.optimum_plan()
    assert "optimum_message" not in res.extras


def test_the_command_line_says_so_in_one_line_and_exits_3(no_casadi, capsys, tmp_path):
    from sheetsteer.cli import main

    rc = main(["plan", "--out", str(tmp_path / "p.csv"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 3
    assert err.count("\n") == 1 and "casadi" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())
