"""Matplotlib figures: trajectories in side and top view with the table drawn to scale."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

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


# -- the player loop ----------------------------------------------------------------------

AXIS_COLORS = ("tab:red", "tab:green", "tab:blue")  # x, y, z


def _truth_at(times: np.ndarray, run_time: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(times, run_time, values[:, j]) for j in range(3)], axis=1)


def _mark_events(ax, result, label: bool = False) -> None:
    """The ball's bounce and the racket's contact as vertical lines."""
    for event in result.ball.events:
        if event.kind == "table" and (result.hit is None or event.time < result.hit.time):
            ax.axvline(event.time, color="0.5", ls=":", lw=1, label="bounce" if label else None)
    if result.hit is not None:
        ax.axvline(result.hit.time, color="k", ls="--", lw=1, label="contact" if label else None)
        freeze = result.config.freeze_s
        ax.axvspan(result.hit.time - freeze, result.hit.time, color="0.85", alpha=0.5,
                   label=f"freeze ({freeze * 1e3:g} ms)" if label else None)  # fmt: skip


def plot_play(result, path: str) -> None:
    """``drake-tt play --plot``: the estimate (±1σ) against the truth over time (position
    error and spin), and the re-plans over time (predicted hit time and hit point, solve
    time, which re-plans handed a new stroke to the arm)."""
    fig, axes = plt.subplots(3, 2, figsize=(13, 10), sharex=True, constrained_layout=True)
    (pos, spin), (hit_time, hit_point), (solve, landing) = axes
    run = result.ball
    names = ("x", "y", "z")
    end = result.hit.time if result.hit is not None else run.time[-1]
    history = [h for h in result.history if h[0] <= end]  # after the hit: no model
    if history:
        t = np.array([h[0] for h in history])
        mean = np.array([h[1] for h in history])
        std = np.array([h[2] for h in history])
        truth_p = _truth_at(t, run.time, run.position)
        for j, c in enumerate(AXIS_COLORS):
            err = (mean[:, j] - truth_p[:, j]) * 1e3
            pos.fill_between(t, -std[:, j] * 1e3, std[:, j] * 1e3, color=c, alpha=0.15, lw=0)
            pos.plot(t, err, color=c, lw=1.2, label=f"{names[j]}: estimate − truth")
        pos.plot([], [], color="0.6", lw=6, alpha=0.4, label="±1σ (estimate)")
        lim = max(3.0 * result.camera.noise_m * 1e3, 2.0)
        pos.set_ylim(-lim, lim)
        for j, c in enumerate(AXIS_COLORS):
            spin.fill_between(t, mean[:, 6 + j] - std[:, 6 + j], mean[:, 6 + j] + std[:, 6 + j],
                              color=c, alpha=0.15, lw=0)  # fmt: skip
            spin.plot(t, mean[:, 6 + j], color=c, lw=1.2, label=f"ω{names[j]} estimate ±1σ")
        inside = run.time <= end
        for j, c in enumerate(AXIS_COLORS):
            spin.plot(run.time[inside], run.spin[inside, j], color=c, ls="--", lw=1.5,
                      label=f"ω{names[j]} truth")  # fmt: skip
        top = np.abs(run.spin[inside]).max() if inside.any() else 0.0
        spin.set_ylim(-max(50.0, 1.5 * top), max(50.0, 1.5 * top))
    cam = result.camera
    camera = f"{cam.rate_hz:g} Hz, σ {cam.noise_m * 1e3:g} mm, {cam.latency_s * 1e3:g} ms latency"
    pos.set(ylabel="position error (mm)", title=f"ball estimate − truth (camera {camera})")
    spin.set(ylabel="spin (rad/s)", title="spin: estimate (±1σ) and truth")

    replans = result.replans
    rt = np.array([r.time for r in replans]) if replans else np.zeros(0)
    handed = [r for r in replans if r.handed_over]
    ht = np.array([r.time for r in handed])
    if handed:
        hit_time.plot(ht, [r.hit_time for r in handed], "o-", color="tab:purple", ms=4,
                      label="planned hit time (strokes handed over)")  # fmt: skip
        hit_time.margins(y=0.1)
        points = np.array([r.hit_point for r in handed])
        if result.hit is not None:  # against the actual contact, in mm
            points = (points - result.hit.position) * 1e3
        for j, c in enumerate(AXIS_COLORS):
            hit_point.plot(ht, points[:, j], "o-", color=c, ms=4, label=f"planned hit {names[j]}")
        land = np.array([r.landing for r in handed])
        for j, c in enumerate(AXIS_COLORS[:2]):
            landing.plot(ht, (land[:, j] - result.target[j]) * 1e3, "o-", color=c, ms=4,
                         label=f"planned landing {names[j]} − target")  # fmt: skip
    if result.hit is not None:
        hit_time.axhline(result.hit.time, color="k", lw=1, alpha=0.6, label="actual contact time")
        hit_point.axhline(0.0, color="k", lw=1, alpha=0.6, label="actual contact")
        if handed:  # the late (converged) plans in view; the first ones may be far off
            late = np.abs(points[len(points) // 2 :]).max()
            hit_point.set_ylim(-min(100.0, 3 * late + 5.0), min(100.0, 3 * late + 5.0))
    if result.landing is not None:
        for j, c in enumerate(AXIS_COLORS[:2]):
            err = (result.landing.position[j] - result.target[j]) * 1e3
            landing.axhline(err, color=c, ls="--", lw=1, alpha=0.7)
        landing.plot([], [], color="0.3", ls="--", lw=1, label="actual landing (dashed)")
    if replans:
        colors = ["tab:purple" if r.handed_over else "tab:orange" for r in replans]
        width = 0.6 / result.config.replan_rate_hz
        # The critical path (what the stroke waits for); the check beside it is not.
        critical = [(r.critical_s if r.critical_s is not None else r.solve_time_s) * 1e3
                    for r in replans]  # fmt: skip
        solve.bar(rt, critical, width=width, color=colors)
        solve.set_yscale("log")
        solve.add_artist(solve.legend(
            handles=[Patch(color="tab:purple", label="a new stroke took effect"),
                     Patch(color="tab:orange", label="kept the current stroke")],
            loc="upper right", fontsize=7, framealpha=0.85))  # fmt: skip
        solve.axhline(result.camera.period * 1e3, color="0.4", ls=":", lw=1,
                      label=f"one camera period ({result.camera.period * 1e3:.1f} ms)")  # fmt: skip
    hit_time.set(ylabel="planned hit time (s)", title="re-plans: the planned hit")
    where = "planned − actual contact (mm)" if result.hit is not None else "planned (m)"
    hit_point.set(ylabel=f"hit point: {where}", title="re-plans: the ball at the planned hit")
    solve.set(ylabel="critical path (ms)", xlabel="time since the opponent's hit (s)",
              title="re-plans: critical path (ball program and stroke)")  # fmt: skip
    landing.set(ylabel="landing − target (mm)", xlabel="time since the opponent's hit (s)",
                title="re-plans: the planned landing")  # fmt: skip
    for i, ax in enumerate(axes.flat):
        _mark_events(ax, result, label=(i == 0))
        for r in handed:
            ax.axvline(r.time, color="tab:purple", lw=0.6, alpha=0.2)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right" if ax is hit_time else "best", fontsize=7,
                      framealpha=0.85)  # fmt: skip
    verdict = "returned legally" if result.ok else f"not returned: {result.message}"
    fig.suptitle(f"drake-tt play: {verdict}; thin purple lines: a new stroke took effect")
    fig.savefig(path, dpi=110)
    plt.close(fig)


# The rally's robots: near, far.
RALLY_COLORS = ("tab:blue", "tab:orange")


def plot_rally(result, params, path: str) -> None:
    """A rally's ball over the table, shot by shot: from above and from the side, each
    stretch of the path coloured by the robot that struck it (the serve in grey), every
    bounce and hit marked, the fault named in the title."""
    geometry = params.geometry
    fig, (top, side) = plt.subplots(2, 1, figsize=(9, 7.5), height_ratios=(1.2, 1))
    draw_table_top(top, geometry)
    draw_table_side(side, geometry)
    run = result.ball
    t, p = run.time, run.position
    starts = [0.0] + [s.hit.time for s in result.shots] + [float(t[-1]) + 1e-9]
    for k in range(len(starts) - 1):
        inside = (t >= starts[k]) & (t <= starts[k + 1])
        color = "0.55" if k == 0 else RALLY_COLORS[result.shots[k - 1].hitter]
        top.plot(p[inside, 0], p[inside, 1], "-", color=color, lw=1.1)
        side.plot(p[inside, 0], p[inside, 2], "-", color=color, lw=1.1)
    for e in run.events:
        if e.kind == "table":
            for ax, j in ((top, 1), (side, 2)):
                ax.plot(e.position[0], e.position[j], "o", ms=4, mfc="white", color="k")
        elif e.kind == "racket":
            color = RALLY_COLORS[e.racket if e.racket is not None else 0]
            for ax, j in ((top, 1), (side, 2)):
                ax.plot(e.position[0], e.position[j], "s", ms=5, color=color)
    names = result.robot_names
    handles = [Patch(color="0.55", label="serve" if result.serve else "launcher ball")] + [
        Patch(color=RALLY_COLORS[i], label=f"robot {names[i]}'s shots") for i in range(2)
    ]
    top.legend(handles=handles, loc="upper right", fontsize=8)
    top.set_aspect("equal")
    top.set_xlim(-2.6, 2.6)
    top.set_ylim(-1.3, 1.3)
    side.set_xlim(-2.6, 2.6)
    side.set_ylim(-0.1, 1.0)
    top.set_ylabel("y (m)")
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    end = result.call.reason
    top.set_title(f"{result.length} shots landed; {end}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
