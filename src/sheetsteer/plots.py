"""Figures mirroring the paper's Figs. 5-8; they read results only."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sheetsteer.files import atomic_path  # noqa: E402
from sheetsteer.model.state import S  # noqa: E402
from sheetsteer.result import SheetResult  # noqa: E402

MODE_COLOURS = {"q1": "#dbe9f6", "q2": "#fde0c5", "q3": "#d9f0d3", "q4": "#e8e0f0",
                "q5": "#f0f0d8"}

FIGURE_FILES = ("fig5_path.png", "fig6_position.png", "fig7_steering.png",
                "fig8_wheel_speeds.png")


def shade_modes(ax, res: SheetResult) -> None:
    """Shade the background of a time plot by the active mode, with a legend entry each."""
    seen = set()
    for m, a, b in res.mode_intervals():
        label = (m if m != "q3" or b - a > 0.01 else "q3 (brief)") if m not in seen else None
        seen.add(m)
        ax.axvspan(a, max(b, a + 1e-4), color=MODE_COLOURS.get(m, "#eeeeee"), lw=0,
                   label=label, zorder=0)


def scenario_title(res: SheetResult) -> str:
    """One line naming the maneuver (and an early stop), for figure titles."""
    sc = res.scenario
    text = (f"x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, φ0 = {sc.phi0_deg:g}° → "
            f"({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g}°)")
    if not res.success:
        text += f"   [STOPPED EARLY: {res.termination.value}]"
    return text


def _outline(x: float, y: float, phi: float, size=(297.0, 210.0)) -> np.ndarray:
    L, W = size
    corners = np.array([[-L / 2, -W / 2], [L / 2, -W / 2], [L / 2, W / 2], [-L / 2, W / 2],
                        [-L / 2, -W / 2]])
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    return corners @ rot.T + np.array([x, y])


def _plan(res: SheetResult) -> dict[str, np.ndarray] | None:
    """The tracked plan's table (reference "optimal"), shown beside the run; else None."""
    return None if res.plan is None else res.plan.table()


def plot_path(res: SheetResult, ax=None):
    """Fig. 5: the reference point's path in the plane, sheet outlines at a few instants."""
    if ax is None:
        _, ax = plt.subplots(1, 2, figsize=(11, 4.8), gridspec_kw={"width_ratios": [1.3, 1]})
    ax_sheet, ax_path = ax
    x, y, phi = res.x[:, S.X], res.x[:, S.Y], res.x[:, S.PHI]
    b = res.scenario.mechanism.b_mm
    tc = res.t_converged()
    t_show = min(res.t[-1], tc if tc is not None else res.t[-1])
    idx = np.unique(np.searchsorted(res.t, np.linspace(0.0, t_show, 5)).clip(0, len(res.t) - 1))
    size = (res.scenario.sheet_length_mm, res.scenario.sheet_width_mm)
    for n, k in enumerate(idx):
        o = _outline(x[k], y[k], phi[k], size)
        ax_sheet.plot(o[:, 0], o[:, 1], lw=1, alpha=0.35 + 0.65 * n / max(len(idx) - 1, 1),
                      label=f"t = {res.t[k]:.2f} s")
    ax_sheet.plot([0], [b], "ko", ms=6, label="nip 1 at (0, +b)")
    ax_sheet.plot([0], [-b], "ks", ms=6, label="nip 2 at (0, −b)")
    ax_sheet.set_aspect("equal")
    ax_sheet.set_xlabel("x [mm]")
    ax_sheet.set_ylabel("y [mm]")
    ax_sheet.set_title(f"Sheet ({size[0]:g} × {size[1]:g} mm) at five instants\n"
                       "(errors of mm on a sheet of dm: outlines nearly coincide)", fontsize=9)
    ax_sheet.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=3)
    for m in MODE_COLOURS:
        sel = res.mode == m
        if sel.any():
            ax_path.plot(np.where(sel, x, np.nan), np.where(sel, y, np.nan), lw=1.5,
                         label=m, color=plt.cm.tab10(int(m[1]) - 1))
    plan = _plan(res)
    if plan is not None:
        ax_path.plot(plan["x_mm"], plan["y_mm"], "k:", lw=1.2, label="plan")
    ax_path.plot(x[0], y[0], "k^", label="start")
    ax_path.plot(res.scenario.x_target_mm, res.scenario.y_target_mm, "r*", ms=10, label="target")
    ax_path.set_xlabel("x [mm]")
    ax_path.set_ylabel("y [mm]")
    ax_path.set_title("Path of the reference point, by mode")
    ax_path.legend(fontsize=8)
    ax_path.grid(alpha=0.3)
    fig = ax_sheet.figure
    fig.suptitle(scenario_title(res), fontsize=10)
    fig.tight_layout()
    return fig


def plot_position(res: SheetResult):
    """Fig. 6: x, y, phi against time with the active mode shaded."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    series = ((res.x[:, S.X], "x [mm]", "x_mm"), (res.x[:, S.Y], "y [mm]", "y_mm"),
              (np.degrees(res.x[:, S.PHI]), "φ [deg]", "phi_deg"))
    plan = _plan(res)
    for ax, (v, lab, col) in zip(axes, series, strict=True):
        shade_modes(ax, res)
        ax.plot(res.t, v, "k", lw=1.2, label="run" if plan is not None else None)
        if plan is not None:
            ax.plot(plan["t_s"], plan[col], "r:", lw=1.4, label="plan")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4, title="mode")
    axes[0].set_title(f"Sheet position against time\n{scenario_title(res)}", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def _two_signals(res: SheetResult, a, b, labels, ylabel, title, plan_cols=None):
    fig, ax = plt.subplots(figsize=(8, 3.8))
    shade_modes(ax, res)
    ax.plot(res.t, a, lw=1.2, label=labels[0])
    ax.plot(res.t, b, "--", lw=1.2, label=labels[1])
    plan = _plan(res)
    if plan is not None and plan_cols is not None:
        for col, lab in zip(plan_cols, labels, strict=True):
            ax.plot(plan["t_s"], plan[col], ":", lw=1.4, label=f"{lab}, plan")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\n{scenario_title(res)}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    return fig


def plot_steering(res: SheetResult):
    """Fig. 7: steering angles phi1, phi2 against time."""
    return _two_signals(res, np.degrees(res.x[:, S.PHI1]), np.degrees(res.x[:, S.PHI2]),
                        ("φ1 (nip 1)", "φ2 (nip 2)"), "steering angle [deg]",
                        "Steering angles of the nips", ("phi1_deg", "phi2_deg"))


def plot_wheel_speeds(res: SheetResult):
    """Fig. 8: wheel speeds theta1_dot, theta2_dot against time."""
    return _two_signals(res, res.x[:, S.THETA1_DOT], res.x[:, S.THETA2_DOT],
                        ("θ̇1 (nip 1)", "θ̇2 (nip 2)"), "wheel speed [rad/s]",
                        "Angular velocities of the wheels",
                        ("theta1_dot_rad_s", "theta2_dot_rad_s"))


def figures(res: SheetResult) -> dict[str, object]:
    """The four figures by file name (not yet saved)."""
    return {
        "fig5_path.png": plot_path(res),
        "fig6_position.png": plot_position(res),
        "fig7_steering.png": plot_steering(res),
        "fig8_wheel_speeds.png": plot_wheel_speeds(res),
    }


def save_figure(fig, path: Path) -> None:
    """Save a figure atomically (temporary file, then rename) and close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)


def plot_schematic(b_mm: float = 50.0, phi1_deg: float = 14.0, phi2_deg: float = 9.0,
                   pose=(-10.0, 10.0, 4.0)):
    """The mechanism: a sheet over two steerable nips at (0, +b) and (0, -b)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    x, y, phi = pose
    o = _outline(x, y, math.radians(phi), size=(220.0, 160.0))
    ax.fill(o[:, 0], o[:, 1], color="#f4f1e8", ec="k", lw=1.2, label="sheet")
    ax.plot(x, y, "k+", ms=10)
    ax.annotate("(x, y), skew φ", (x, y), xytext=(x - 95, y + 40), fontsize=9,
                arrowprops=dict(arrowstyle="->", lw=0.8))
    for k, (py, steer) in enumerate(((b_mm, phi1_deg), (-b_mm, phi2_deg)), start=1):
        c, s = math.cos(math.radians(steer)), math.sin(math.radians(steer))
        w = np.array([[-14, -4], [14, -4], [14, 4], [-14, 4], [-14, -4]])
        rot = np.array([[c, -s], [s, c]])
        pts = w @ rot.T + np.array([0.0, py])
        ax.fill(pts[:, 0], pts[:, 1], color="#555555")
        ax.annotate("", xy=(35 * c, py + 35 * s), xytext=(0, py),
                    arrowprops=dict(arrowstyle="->", lw=1.8, color="C3"))
        ax.text(38 * c + 2, py + 38 * s, f"r θ̇{k} along φ{k}", color="C3", fontsize=9)
        ax.text(-60, py - 14, f"nip {k} (0, {'+' if py > 0 else '−'}b)", fontsize=9)
    ax.annotate("", xy=(60, -100), xytext=(0, -100), arrowprops=dict(arrowstyle="->"))
    ax.annotate("", xy=(0, -40 - 100 + 100), xytext=(0, -100),
                arrowprops=dict(arrowstyle="->"))
    ax.text(62, -103, "x (process)", fontsize=9)
    ax.text(3, -38, "y", fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlim(-140, 140)
    ax.set_ylim(-115, 110)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("Steerable nips: two driven, steered rollers move the sheet in x, y, φ")
    fig.tight_layout()
    return fig


def plot_sensor_layout(sc, ax=None):
    """The edge sensors of ``sensing = "edges"`` over the sheet at its start and target.

    Each line sensor is drawn along its field of view, with the crossing it reads at
    the start (a dot where the edge is in view, a cross where it is not).
    """
    from sheetsteer.sensing.edge_sensors import (
        N_EDGE,
        SENSOR_NAMES,
        SIDE,
        edge_crossing,
        edge_visible,
        pack_sensing,
    )

    if ax is None:
        fig, ax = plt.subplots(figsize=(8.0, 6.4))
    else:
        fig = ax.figure
    size = (sc.sheet_length_mm, sc.sheet_width_mm)
    phi0 = math.radians(sc.phi0_deg)
    start = _outline(sc.x0_mm, sc.y0_mm, phi0, size)
    target = _outline(sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg), size)
    ax.fill(start[:, 0], start[:, 1], color="#f3efe2", zorder=1)
    ax.plot(start[:, 0], start[:, 1], color="#8a7a4a", lw=1.2, zorder=2,
            label=f"sheet at the start ({sc.x0_mm:g}, {sc.y0_mm:g}, {sc.phi0_deg:g}°)")
    ax.plot(target[:, 0], target[:, 1], color="0.5", lw=0.8, ls="--", zorder=2,
            label="sheet at the target")
    b = sc.mechanism.b_mm
    ax.plot([0, 0], [b, -b], "o", color="k", ms=7, zorder=4, label="nips (0, ±b)")
    ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm, sc.x_target_mm, False)
    for i in range(N_EDGE):
        line, centre, half = ep.line[i], ep.centre[i], ep.half_fov[i]
        side = ep.kind[i] == SIDE
        xs, ys = ([line, line], [centre - half, centre + half]) if side else (
            [centre - half, centre + half], [line, line])
        ax.plot(xs, ys, color="#c0392b", lw=5, solid_capstyle="butt", zorder=3,
                label="line sensors (field of view)" if i == 0 else None)
        v, _ = edge_crossing(ep, i, sc.x0_mm, sc.y0_mm, phi0)
        seen = edge_visible(ep, i, sc.x0_mm, sc.y0_mm, phi0)
        px, py = (line, v) if side else (v, line)
        if seen:
            ax.plot(px, py, "o", color="#1f4e9c", ms=6, zorder=5)
        ax.annotate(SENSOR_NAMES[i] + ("" if seen else " (edge out of view)"),
                    (xs[1], ys[1]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.plot([], [], "o", color="#1f4e9c", label="edge crossing read at the start")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (process direction)")
    ax.set_ylabel("y [mm]")
    ax.set_title("Edge sensors: two side-edge lines at x = ±100 mm, one lead-edge line")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)
    ax.grid(alpha=0.3)
    return fig


def plot_estimation(res: SheetResult):
    """Estimates of x, y, phi against the truth (errors with the +-2 sigma band), and
    when each edge sensor gave a reading."""
    rec = res.estimates
    if rec is None:
        raise ValueError("plot_estimation needs a run with sensing = 'edges'")
    t = rec["t"]
    err = rec["estimate"][:, :3] - rec["truth"]
    sig = rec["sigma"]
    scale = (1e3, 1e3, 1e3 * 180 / math.pi)
    names = ("x [µm]", "y [µm]", "φ [mdeg]")
    fig, axes = plt.subplots(4, 1, figsize=(8.0, 8.0), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 3, 1.4]})
    for c in range(3):
        ax = axes[c]
        ax.fill_between(t, -2 * sig[:, c] * scale[c], 2 * sig[:, c] * scale[c],
                        color="#cfe0f3", lw=0, label="±2σ")
        ax.plot(t, err[:, c] * scale[c], color="#1f4e9c", lw=0.6, label="estimate − truth")
        lim = 4 * np.nanpercentile(2 * sig[:, c] * scale[c], 90)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(names[c])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    for i in range(len(rec["sensors"])):
        axes[3].fill_between(t, i + 0.1, i + 0.9, where=rec["seen"][:, i], color="#c0392b",
                             lw=0, step="post")
    axes[3].set_yticks([0.5, 1.5, 2.5], list(rec["sensors"]))
    axes[3].set_ylim(0, 3)
    axes[3].set_xlabel("t [s]")
    axes[0].set_title("Observer: estimation error with ±2σ, and when each sensor read an edge")
    return fig
