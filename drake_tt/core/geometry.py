"""Signed distances between the ball and the fixed scene (table top, net, floor) and the
racket blade, for the simulator's witness functions. Floats only (no Drake types).

Every distance is continuous in the ball's position, so a witness built on it changes sign
exactly once when the ball touches the object, also at edges and rims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_tt.core.params import TableGeometry


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in W, by centre and half extents (m)."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]

    def signed_distance(self, p: np.ndarray) -> float:
        """Distance from ``p`` to the box surface, negative inside (m)."""
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        (cx, cy, cz), (hx, hy, hz) = self.center, self.half_size
        qx, qy, qz = abs(x - cx) - hx, abs(y - cy) - hy, abs(z - cz) - hz
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, qy, qz), 0.0)

    def signed_distances(self, points: np.ndarray) -> np.ndarray:
        """:meth:`signed_distance` of many points (N, 3) at once (N,); the scalar one is
        for witness functions, where numpy's call overhead would dominate."""
        q = np.abs(np.asarray(points, dtype=float) - self.center) - self.half_size
        outside = np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=1))
        return outside + np.minimum(np.max(q, axis=1), 0.0)

    def closest_point(self, p: np.ndarray) -> np.ndarray:
        """The point of the (solid) box nearest to ``p`` (``p`` itself when inside)."""
        lo = np.subtract(self.center, self.half_size)
        hi = np.add(self.center, self.half_size)
        return np.clip(p, lo, hi)


def table_top_box(geometry: TableGeometry) -> Box:
    """The playing top: its upper face is the plane z = 0."""
    return Box(
        center=(0.0, 0.0, -0.5 * geometry.thickness),
        half_size=(geometry.half_length, geometry.half_width, 0.5 * geometry.thickness),
    )


def net_box(geometry: TableGeometry) -> Box:
    """The net, from the playing surface up to its top, posts included."""
    half_span = geometry.half_width + geometry.net_overhang
    return Box(
        center=(0.0, 0.0, 0.5 * geometry.net_height),
        half_size=(0.5 * geometry.net_thickness, half_span, 0.5 * geometry.net_height),
    )


def disc_distance(
    p: np.ndarray, center: np.ndarray, normal: np.ndarray, radius: float
) -> tuple[float, float, float]:
    """Distance from ``p`` to a flat disc, with the normal offset and the in-plane radius.

    Returns (distance, d_n, rho): d_n = n·(p − c) is the height above the disc's plane
    (positive on the face the normal points out of), rho the distance from the axis.
    """
    offset = p - center
    d_n = float(offset @ normal)
    in_plane = offset - d_n * normal
    rho = float(math.sqrt(in_plane @ in_plane))
    if rho <= radius:
        return abs(d_n), d_n, rho
    return math.hypot(rho - radius, d_n), d_n, rho


def is_over_table(p: np.ndarray, geometry: TableGeometry) -> bool:
    """Whether the point's (x, y) lies on the playing surface (lines included)."""
    return abs(p[0]) <= geometry.half_length and abs(p[1]) <= geometry.half_width


def check_target(target, geometry: TableGeometry) -> np.ndarray:
    """The landing target as a finite (x, y) point strictly inside the opponent's half
    (0 < x < L/2, |y| < W/2); raises ValueError naming ``target`` otherwise. The one
    target check of every command and library entry."""
    try:
        point = np.asarray(target, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"target {target!r} is not a pair of numbers (x, y) in m") from None
    if point.size != 2 or not np.all(np.isfinite(point)):
        raise ValueError(f"target {point.tolist()} is not a finite pair of numbers (x, y) in m")
    x, y = float(point[0]), float(point[1])
    if not (0.0 < x < geometry.half_length and abs(y) < geometry.half_width):
        raise ValueError(
            f"target ({x:g}, {y:g}) m is not on the opponent's half "
            f"(0 < x < {geometry.half_length:g} m, |y| < {geometry.half_width:g} m)"
        )
    return point
