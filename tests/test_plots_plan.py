"""Figures 5-8 show the tracked plan beside the run (issue 9, item 3)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from sheetsteer import paper_scenario, simulate  # noqa: E402
from sheetsteer.plots import figures  # noqa: E402


def _lines(fig, label_part):
    return [ln for ax in fig.axes for ln in ax.get_lines() if label_part in str(ln.get_label())]


def test_figures_draw_the_plan_beside_an_optimal_run():
    res = simulate(paper_scenario(reference="optimal", t_end_s=0.3))
    plan = res.plan.table()
    figs = figures(res)
    pos = _lines(figs["fig6_position.png"], "plan")
    assert len(pos) == 3  # x, y, phi
    np.testing.assert_allclose(pos[0].get_ydata(), plan["x_mm"])
    np.testing.assert_allclose(pos[2].get_ydata(), plan["phi_deg"])
    assert len(_lines(figs["fig5_path.png"], "plan")) == 1
    assert len(_lines(figs["fig7_steering.png"], "plan")) == 2
    wheels = _lines(figs["fig8_wheel_speeds.png"], "plan")
    np.testing.assert_allclose(wheels[1].get_ydata(), plan["theta2_dot_rad_s"])


def test_figures_of_a_paper_run_have_no_plan():
    figs = figures(simulate(paper_scenario(t_end_s=0.2)))
    assert all(not _lines(f, "plan") for f in figs.values())
