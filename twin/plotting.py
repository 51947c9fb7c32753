"""Figures of recorded runs (matplotlib, kept apart from the model).

The analogues of the paper's Figs 10-14: the motion (path with the robot drawn at several
instants, pose against time, caster postures), the tracking errors, and close-up top views.
Each function saves its figure and returns it (a :class:`matplotlib.figure.Figure`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from twin.model.params import RobotParams
from twin.sim import Run

if TYPE_CHECKING:
    from twin.sim.compare import Comparison

__all__ = [
    "PLATFORM_LENGTH",
    "PLATFORM_WIDTH",
    "draw_robot",
    "plot_comparison",
    "plot_errors",
    "plot_motion",
    "plot_topviews",
]

PLATFORM_LENGTH = 1.1  # m, along the platform's X axis (Section 5.1)
PLATFORM_WIDTH = 0.6  # m


def draw_robot(ax: Any, params: RobotParams, q: Sequence[float], color: str = "C0", alpha: float = 1.0) -> None:
    """Draw the platform outline, both steering axes and both casters' wheels at pose q (5,)."""
    x, y, phi, phi1, phi2 = q
    c, s = np.cos(phi), np.sin(phi)
    X, Y = np.array([c, s]), np.array([-s, c])
    p = np.array([x, y])
    signs = ((1, 1), (-1, 1), (-1, -1), (1, -1), (1, 1))
    corners = [p + a * PLATFORM_LENGTH / 2 * X + b * PLATFORM_WIDTH / 2 * Y for a, b in signs]
    ax.plot(*np.array(corners).T, color=color, alpha=alpha, lw=1.0)
    for axis_offset, phi_i, r, d, s_i in ((params.L1, phi1, params.r1, params.d1, params.s1),
                                          (-params.L2, phi2, params.r2, params.d2, params.s2)):
        axis = p + axis_offset * X
        Xi = np.array([np.cos(phi_i), np.sin(phi_i)])
        Yi = np.array([-np.sin(phi_i), np.cos(phi_i)])
        axle = axis - s_i * Xi
        ax.plot(*np.array([axis, axle]).T, color=color, alpha=alpha, lw=1.0)
        ax.plot(*np.array([axle - d * Yi, axle + d * Yi]).T, color=color, alpha=alpha, lw=0.8)
        for side in (-1, 1):
            centre = axle + side * d * Yi
            ax.plot(*np.array([centre - r * Xi, centre + r * Xi]).T, color=color, alpha=alpha, lw=2.5)
        ax.plot(*axis, "o", color=color, alpha=alpha, ms=3)


def _finish(fig: Figure, path: str | Path, title: str) -> Figure:
    """Title, lay out and save a figure (a :class:`matplotlib.figure.Figure`: no pyplot, no
    global backend); return it."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig


def _instants(run: Run, count: int) -> np.ndarray:
    return np.linspace(0, len(run.t) - 1, count).round().astype(int)


def plot_motion(run: Run, params: RobotParams, path: str | Path, title: str = "", snapshots: int = 6) -> Figure:
    """Path and robot at several instants; x, y, phi against time; caster postures (Figs 10, 12)."""
    fig = Figure(figsize=(16, 5))
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.3, 1, 1]})
    top, pose, casters = axes
    top.plot(run.xd[:, 0], run.xd[:, 1], "k--", lw=1, label="desired")
    top.plot(run.q[:, 0], run.q[:, 1], "C1", lw=1.5, label="robot")
    labels: list[tuple[np.ndarray, list[str]]] = []  # one label per place: "0 s, 60 s" where a path closes
    for k in _instants(run, snapshots):
        draw_robot(top, params, run.q[k], alpha=0.6)
        here = run.q[k, :2]
        near = next((names for where, names in labels if np.linalg.norm(where - here) < 0.05), None)
        if near is None:
            labels.append((here, [f"{run.t[k]:.0f} s"]))
        else:
            near.append(f"{run.t[k]:.0f} s")
    for where, names in labels:
        top.annotate(", ".join(names), where, fontsize=8, xytext=(4, 4), textcoords="offset points")
    top.set(xlabel="x [m]", ylabel="y [m]", title="path and postures", aspect="equal")
    top.legend(loc="best", fontsize=8)
    for i, (label, unit) in enumerate((("x", "m"), ("y", "m"), ("phi", "rad"))):
        pose.plot(run.t, run.q[:, i], f"C{i}", label=f"{label} [{unit}]")
        pose.plot(run.t, run.xd[:, i], f"C{i}", ls="--", lw=0.8)
    pose.set(xlabel="t [s]", title="position and posture (dashed: desired)")
    pose.legend(fontsize=8)
    casters.plot(run.t, run.q[:, 3], label="phi1 [rad]")
    casters.plot(run.t, run.q[:, 4], label="phi2 [rad]")
    casters.plot(run.t, run.q[:, 2], "k:", lw=0.8, label="phi [rad]")
    casters.set(xlabel="t [s]", title="caster postures")
    casters.legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _finish(fig, path, title)


def plot_errors(run: Run, path: str | Path, title: str = "", reference: dict[str, np.ndarray] | None = None) -> Figure:
    """Errors e_x, e_y [m] and e_phi [rad] against time (Figs 11, 13); ``reference`` curves dashed."""
    fig = Figure(figsize=(8, 7))
    axes = fig.subplots(3, 1, sharex=True)
    for i, (ax, label) in enumerate(zip(axes, ("e_x [m]", "e_y [m]", "e_phi [rad]"))):
        ax.plot(run.t, run.e[:, i], f"C{i}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for name, curve in (reference or {}).items():
        axes[2].plot(run.t, curve, "k--", lw=0.8, label=name)
        axes[2].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return _finish(fig, path, title)


def plot_topviews(run: Run, params: RobotParams, path: str | Path, times: Sequence[float], window: float = 2.0,
                  title: str = "") -> Figure:
    """Close-ups of the robot around given times, drawn every 0.5 s over +-1 s (Fig 14)."""
    fig = Figure(figsize=(3.2 * len(times), 3.6))
    axes = fig.subplots(1, len(times))
    for ax, t in zip(np.atleast_1d(axes), times):
        ks = [k for k in np.searchsorted(run.t, np.arange(t - 1.0, t + 1.01, 0.5)) if k < len(run.t)]
        for j, k in enumerate(ks):
            draw_robot(ax, params, run.q[k], color=f"C{j}", alpha=0.8)
        centre = run.q[ks[len(ks) // 2], :2]
        ax.plot(run.xd[:, 0], run.xd[:, 1], "k--", lw=0.6)
        half = window / 2
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
               aspect="equal", title=f"around {t:.0f} s")
        ax.tick_params(labelsize=7)
    return _finish(fig, path, title)


def plot_comparison(comparison: Comparison, path: str | Path, title: str = "") -> Figure:
    """One scenario on the paper's plant and on the exact plant, same controller.

    Paths; tracking errors of both runs; the exact-plant run minus the paper-plant run (pose,
    caster angles wrapped to (-pi, pi], torques); and the paper model's acceleration error
    a_paper - a_exact (K+1, 3) along the exact run, for the torques applied there.
    """
    paper, exact = comparison.paper, comparison.exact
    fig = Figure(figsize=(16, 8.5))
    axes = fig.subplots(2, 3)
    (top, errors, pose), (casters, torques, model) = axes
    top.plot(exact.xd[:, 0], exact.xd[:, 1], "k--", lw=1, label="desired")
    top.plot(paper.q[:, 0], paper.q[:, 1], "C0", lw=1.2, label="paper plant")
    top.plot(exact.q[:, 0], exact.q[:, 1], "C3", lw=1.2, label="exact plant")
    top.set(xlabel="x [m]", ylabel="y [m]", title="paths", aspect="equal")
    top.legend(fontsize=8)
    for i, label in enumerate(("e_x [m]", "e_y [m]", "e_phi [rad]")):
        errors.plot(paper.t, paper.e[:, i], f"C{i}", lw=1.0, label=label)  # the colour says the axis
        errors.plot(exact.t, exact.e[:, i], f"C{i}", ls="--", lw=1.0)  # the style the plant (in the title)
    errors.set(xlabel="t [s]", title="tracking errors (solid: paper plant, dashed: exact)")
    errors.legend(fontsize=8, loc="best")
    diff = comparison.pose_difference
    for i, label in enumerate(("x [m]", "y [m]", "phi [rad]")):
        pose.plot(exact.t, diff[:, i], f"C{i}", label=label)
    pose.set(xlabel="t [s]", title="pose, exact plant - paper plant")
    pose.legend(fontsize=8)
    casters.plot(exact.t, diff[:, 3], label="phi1 [rad]")
    casters.plot(exact.t, diff[:, 4], label="phi2 [rad]")
    casters.set(xlabel="t [s]", title="caster angles, exact plant - paper plant")
    casters.legend(fontsize=8)
    for i, label in enumerate(("u_r1", "u_l1", "u_r2", "u_l2")):
        torques.plot(exact.t, comparison.torque_difference[:, i], f"C{i}", lw=1.0, label=label)
    torques.set(xlabel="t [s]", ylabel="[N m]", title="torques, exact plant - paper plant")
    torques.legend(fontsize=8)
    err = comparison.acceleration_error
    for i, label in enumerate(("x [m/s^2]", "y [m/s^2]", "phi [rad/s^2]")):
        model.plot(exact.t, err[:, i], f"C{i}", lw=1.0, label=label)
    model.set(xlabel="t [s]", title="model error a_paper - a_exact (applied torques)")
    model.legend(fontsize=8)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    return _finish(fig, path, title)
