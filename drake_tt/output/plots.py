"""Matplotlib figures: trajectories in side and top view with the table drawn to scale."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_tt.core.params import RacketParams, TableGeometry  # noqa: E402


@dataclass
class Trace:
    """One ball trajectory to draw, with an optional racket at the hit."""

    label: str
    position: np.ndarray  # (N, 3)
    color: str
    racket_position: np.ndarray | None = None
    racket_normal: np.ndarray | None = None
    racket_radius: float = RacketParams().radius  # m, the one source: drake_tt.core.params
    style: str = "-"  # matplotlib format: "-" a line, "o" knots as dots
    width: float = 1.5


ITTF = TableGeometry()


def draw_table_side(ax, geometry: TableGeometry = ITTF) -> None:
    L = geometry.half_length
    ax.fill_between([-L, L], [-geometry.thickness] * 2, [0, 0], color="#1f3f8f", label="table")
    ax.plot([0, 0], [0, geometry.net_height], color="k", lw=2, label="net")


def draw_table_top(ax, geometry: TableGeometry = ITTF) -> None:
    L, W = geometry.half_length, geometry.half_width
    ax.add_patch(plt.Rectangle((-L, -W), 2 * L, 2 * W, color="#1f3f8f", alpha=0.9, label="table"))
    ax.plot([-L, L], [0, 0], color="w", lw=0.8)
    span = W + geometry.net_overhang
    ax.plot([0, 0], [-span, span], color="k", lw=2, label="net")


def _racket_segment(center, normal, radius, axes):
    """The blade's edge-on segment in the plane of ``axes`` (e.g. (0, 2) for x-z)."""
    n = np.array([normal[axes[0]], normal[axes[1]]])
    n = n / max(np.linalg.norm(n), 1e-9)
    along = np.array([-n[1], n[0]])
    c = np.array([center[axes[0]], center[axes[1]]])
    return np.array([c - radius * along, c + radius * along])


def plot_traces(
    traces: Sequence[Trace],
    path: str,
    title: str,
    target: Sequence[float] | None = None,
    annotate_elevation: bool = True,
) -> None:
    """Side (x-z) and top (x-y) views of the traces, table and net to scale."""
    fig, (side, top) = plt.subplots(2, 1, figsize=(9, 7.5), constrained_layout=True)
    draw_table_side(side)
    draw_table_top(top)
    for tr in traces:
        kw = dict(color=tr.color, label=tr.label, lw=tr.width, ms=4)
        side.plot(tr.position[:, 0], tr.position[:, 2], tr.style, **kw)
        top.plot(tr.position[:, 0], tr.position[:, 1], tr.style, **kw)
        if tr.racket_position is not None:
            seg = _racket_segment(tr.racket_position, tr.racket_normal, tr.racket_radius, (0, 2))
            side.plot(seg[:, 0], seg[:, 1], color=tr.color, lw=5, alpha=0.6, solid_capstyle="butt")
            if annotate_elevation:
                elevation = np.degrees(np.arcsin(np.clip(tr.racket_normal[2], -1, 1)))
                side.annotate(
                    f"face {elevation:+.1f}°",
                    tr.racket_position[[0, 2]],
                    xytext=(10, 12 if elevation > 0 else -18),
                    textcoords="offset points",
                    color=tr.color,
                    fontsize=9,
                )
            seg = _racket_segment(tr.racket_position, tr.racket_normal, tr.racket_radius, (0, 1))
            top.plot(seg[:, 0], seg[:, 1], color=tr.color, lw=5, alpha=0.6, solid_capstyle="butt")
    if target is not None:
        top.plot(target[0], target[1], "x", color="orange", ms=12, mew=3, label="target")
    side.set(xlabel="x (m)", ylabel="z (m)", title=f"{title} — side view")
    top.set(xlabel="x (m)", ylabel="y (m)", title="top view")
    for ax in (side, top):
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    side.set_xlim(-2.2, 1.8)
    top.set_xlim(-2.2, 1.8)
    side.set_ylim(-0.1, max(0.8, max(float(t.position[:, 2].max()) for t in traces) + 0.1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
