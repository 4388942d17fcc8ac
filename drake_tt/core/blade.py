"""The racket blade against the table top.

The blade is the flat disc of the racket frame's face (centre ``c``, unit normal ``n``,
radius :attr:`RacketParams.radius`), as the ball simulator models it. The table top is
the slab ``z`` in [-thickness, 0] over the playing surface's x/y extent.

Two functions, for two uses:

- :func:`blade_table_clearance` — a closed-form, conservative clearance for programs
  (scalar-agnostic: float, AutoDiff): positive when the whole disc is above the table
  plane or its footprint lies off the table.
- :func:`blade_table_depth` — the exact depth of the disc inside the table top, for
  independent checks (floats only).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from pydrake.math import sqrt as _sqrt

from drake_tt.core.params import TableGeometry

# Keeps the footprint's extent differentiable at a face whose normal is along x or y
# (where the exact extent has a kink); adds at most radius * 1e-3 to the extent.
_SMOOTHING = 1e-3


def _value(x) -> float:
    return float(x.value()) if hasattr(x, "value") else float(x)


def _largest(values):
    """The largest of ``values`` (by value; keeps its derivatives for AutoDiff)."""
    best = values[0]
    for v in values[1:]:
        if _value(v) > _value(best):
            best = v
    return best


def blade_table_clearance(
    center, normal, radius: float, geometry: TableGeometry, height: float = 0.0
):
    """A lower bound of how far the disc is clear of the table top (m; scalar-agnostic).

    The larger of (a) the height of the disc's lowest point above the table plane,
    ``c_z - r sqrt(1 - n_z^2)``, less ``height`` (a clearance asked for), and (b) how
    far the footprint's bounding box (half extents ``r sqrt(1 - n_x^2)``,
    ``r sqrt(1 - n_y^2)``) lies outside the table's x/y extent. Either positive means
    the blade does not touch the table. With the whole footprint over the table it is
    positive exactly when the disc is above the table plane (by ``height``), and then it
    is the lowest point's height (less ``height``)."""
    eps = _SMOOTHING**2
    L, W = geometry.half_length, geometry.half_width
    lowest = center[2] - radius * _sqrt(1.0 - normal[2] * normal[2] + eps) - height
    ex = radius * _sqrt(1.0 - normal[0] * normal[0] + eps)
    ey = radius * _sqrt(1.0 - normal[1] * normal[1] + eps)
    gaps = [
        -L - center[0] - ex,
        center[0] - ex - L,
        -W - center[1] - ey,
        center[1] - ey - W,
    ]
    return _largest([lowest, *gaps])


def blade_may_reach_table(
    box_lower, box_upper, radius: float, geometry: TableGeometry, clearance: float
) -> bool:
    """Whether a disc of ``radius`` centred anywhere in the box (any orientation) could
    be over the table and come within ``clearance`` above it (where
    :func:`blade_table_clearance` with that height can be negative)."""
    L, W = geometry.half_length, geometry.half_width
    overlaps = (
        box_upper[0] + radius > -L
        and box_lower[0] - radius < L
        and box_upper[1] + radius > -W
        and box_lower[1] - radius < W
    )
    return bool(overlaps and box_lower[2] - radius < clearance)


def blade_table_depth(
    center: np.ndarray, normal: np.ndarray, radius: float, geometry: TableGeometry
) -> float:
    """How deep the disc reaches into the table top (m below its surface, over the
    table; 0 when it is clear). Exact: the lowest (highest) point of the part of the
    disc over the table is the disc's own lowest (highest) point, an end of a chord
    the table's edges cut, or a corner of the table inside the disc. A disc entirely
    below the slab is clear."""
    center = np.asarray(center, dtype=float)
    normal = np.asarray(normal, dtype=float)
    normal = normal / np.linalg.norm(normal)
    if center[2] - radius >= 0.0:
        return 0.0
    # An orthonormal basis (a, b) of the disc's plane.
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = np.cross(normal, helper)
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    basis = np.column_stack([a, b])  # world = centre + basis @ (u, v)
    L, W = geometry.half_length, geometry.half_width
    # The table's x/y extent as half-planes rows @ (u, v) <= limits in the disc's plane.
    rows = np.array([basis[0], -basis[0], basis[1], -basis[1]])
    limits = np.array([L - center[0], L + center[0], W - center[1], W + center[1]])
    candidates = [np.zeros(2)]
    slope = basis[2]  # z = c_z + slope @ (u, v)
    if np.linalg.norm(slope) > 0.0:
        down = radius * slope / np.linalg.norm(slope)
        candidates += [-down, down]  # the disc's lowest and highest points
    for row, limit in zip(rows, limits, strict=True):
        norm2 = row @ row
        if norm2 < 1e-24:
            continue
        foot = limit * row / norm2  # the line's point nearest the centre
        half = radius * radius - foot @ foot
        if half < 0.0:
            continue
        along = np.array([-row[1], row[0]]) / math.sqrt(norm2)
        candidates += [foot + math.sqrt(half) * along, foot - math.sqrt(half) * along]
    for (r1, l1), (r2, l2) in itertools.combinations(zip(rows, limits, strict=True), 2):
        matrix = np.array([r1, r2])
        if abs(np.linalg.det(matrix)) < 1e-12:
            continue
        candidates.append(np.linalg.solve(matrix, [l1, l2]))
    points = np.array(candidates)
    tol = 1e-12
    inside = (np.einsum("ij,ij->i", points, points) <= radius * radius * (1 + 1e-9)) & np.all(
        points @ rows.T <= limits + tol, axis=1
    )
    if not inside.any():
        return 0.0
    heights = center[2] + points[inside] @ slope
    lowest, highest = float(heights.min()), float(heights.max())
    if lowest >= 0.0 or highest <= -geometry.thickness:
        return 0.0
    return -lowest
