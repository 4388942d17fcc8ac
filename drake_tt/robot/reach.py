"""Where the arm can play a hit: a reachability map of face-centre positions and face
normals, built offline by inverse kinematics and interpolated in the ball program.

The map is the arm's (its URDF with the racket), in its base frame B. Joint A1 turns the
whole arm about B's z axis, so whether the face centre can be at p with normal n depends
on four numbers only: the distance r of p from the A1 axis, its height h in B, the
normal's azimuth relative to the direction of p, β = az(n) − atan2(p_y, p_x), and the
normal's elevation. The map stores, on a grid over (r, h, β, elevation), a signed
distance in metres: positive inside the reachable set (roughly how far the face centre
can move in the (r, h) plane before the arm cannot follow), negative outside (exactly the
distance from the closest face-centre position the arm reaches with that normal).

A cell places the map: its arm's base pose, and with a rail the carriage's travel (the
margin of a hit is then the best over the carriage's positions). Built by
:mod:`drake_tt.robot.reach_build` (``make reach-map``); the build records the
SHA-256 of the models it was built from, and loading a map for other models is an error.
docs/design.md, "Reachability map", gives the grid and its measured accuracy.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from drake_tt.core import compiled
from drake_tt.robot.cell import CellError, RobotCell, load_cell

REACHED_M = 1e-3  # a node is reachable when IK puts the face centre within this
NORMAL_TOLERANCE = 1e-3  # rad, the face normal in the map's inverse kinematics
FAR_M = 0.5  # the margin of a node with no unreachable node in its slice


@dataclass(frozen=True, eq=False)
class ReachMap:
    """The grid (axes r, h in m; β, elevation in rad) and its signed margins (m)."""

    r: np.ndarray
    h: np.ndarray
    beta: np.ndarray
    elevation: np.ndarray
    margin: np.ndarray  # (r, h, β, elevation)
    residual: np.ndarray  # IK distance of each node (m); 0 where reached
    models_sha256: str  # of the arm and racket URDFs it was built from

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            r=self.r,
            h=self.h,
            beta=self.beta,
            elevation=self.elevation,
            margin=self.margin.astype(np.float32),
            residual=self.residual.astype(np.float32),
            models_sha256=np.array(self.models_sha256),
        )

    @staticmethod
    def load(path: str | Path) -> ReachMap:
        with np.load(path) as data:
            return ReachMap(
                r=data["r"],
                h=data["h"],
                beta=data["beta"],
                elevation=data["elevation"],
                margin=data["margin"].astype(float),
                residual=data["residual"].astype(float),
                models_sha256=str(data["models_sha256"]),
            )


def models_sha256(cell: RobotCell) -> str:
    """The SHA-256 of the arm's and the racket's URDF files (what a map depends on)."""
    digest = hashlib.sha256()
    for name in (cell.arm_model, cell.racket_model):
        digest.update(cell.model_path(name).read_bytes())
    return digest.hexdigest()


# -- evaluation ---------------------------------------------------------------------------


def _locate(g, v):
    """The cell of grid g holding v (clamped) and v's fraction across it."""
    v = min(max(v, g[0]), g[-1])
    i = min(max(np.searchsorted(g, v) - 1, 0), g.size - 2)
    step = g[i + 1] - g[i]
    return i, (v - g[i]) / step, step


def _interpolate(grid_r, grid_h, grid_b, grid_e, values, x):
    """Multilinear interpolation of values at x = (r, h, β, e) and its gradient; outside
    the grid in r or h the value falls by the distance outside (so the gradient points
    back in); β and e are clamped to the grid."""
    i0, f0, s0 = _locate(grid_r, x[0])
    i1, f1, s1 = _locate(grid_h, x[1])
    i2, f2, s2 = _locate(grid_b, x[2])
    i3, f3, s3 = _locate(grid_e, x[3])
    value = g0 = g1 = g2 = g3 = 0.0
    for a in range(2):
        w0, d0 = (f0, 1.0 / s0) if a else (1.0 - f0, -1.0 / s0)
        for b in range(2):
            w1, d1 = (f1, 1.0 / s1) if b else (1.0 - f1, -1.0 / s1)
            for c in range(2):
                w2, d2 = (f2, 1.0 / s2) if c else (1.0 - f2, -1.0 / s2)
                for d in range(2):
                    w3, d3 = (f3, 1.0 / s3) if d else (1.0 - f3, -1.0 / s3)
                    v = values[i0 + a, i1 + b, i2 + c, i3 + d]
                    value += w0 * w1 * w2 * w3 * v
                    g0 += d0 * w1 * w2 * w3 * v
                    g1 += w0 * d1 * w2 * w3 * v
                    g2 += w0 * w1 * d2 * w3 * v
                    g3 += w0 * w1 * w2 * d3 * v
    grad = np.array([g0, g1, g2, g3])
    # Outside in r or h: the value falls by the distance outside.
    for k, g in ((0, grid_r), (1, grid_h)):
        if x[k] < g[0]:
            value -= g[0] - x[k]
            grad[k] = 1.0
        elif x[k] > g[-1]:
            value -= x[k] - g[-1]
            grad[k] = -1.0
    return value, grad


def _rotate(R, v, transpose):
    """R v or Rᵀ v for a 3×3 R (no BLAS in compiled code)."""
    out = np.zeros(3)
    for i in range(3):
        for j in range(3):
            out[i] += (R[j, i] if transpose else R[i, j]) * v[j]
    return out


def _margin_at(grid_r, grid_h, grid_b, grid_e, values, p_B, R_WB, n_W, dn_W):
    """The margin of the face centre at p_B (in B) with the normal n_W (in W), and its
    gradient w.r.t. p_B and the normal's two angles (dn_W: ∂n_W/∂(e, a), 3×2)."""
    n_B = _rotate(R_WB, n_W, True)
    dn_B = np.zeros((3, 2))
    for j in range(2):
        dn_B[:, j] = _rotate(R_WB, np.ascontiguousarray(dn_W[:, j]), True)
    px, py, pz = p_B[0], p_B[1], p_B[2]
    r = math.sqrt(px * px + py * py) + 1e-12
    phi = math.atan2(py, px)
    nxy2 = n_B[0] * n_B[0] + n_B[1] * n_B[1] + 1e-24
    az = math.atan2(n_B[1], n_B[0])
    beta = az - phi
    beta = (beta + math.pi) % (2.0 * math.pi) - math.pi
    nz = min(max(n_B[2], -1.0), 1.0)
    el = math.asin(nz)
    x = np.array([r, pz, beta, el])
    value, g = _interpolate(grid_r, grid_h, grid_b, grid_e, values, x)
    # Chain rule to p_B and (e, a).
    d_p = np.zeros(3)
    d_p[0] = g[0] * px / r + g[2] * (py / (r * r))
    d_p[1] = g[0] * py / r - g[2] * (px / (r * r))
    d_p[2] = g[1]
    d_angles = np.zeros(2)
    cos_el = math.sqrt(max(1.0 - nz * nz, 1e-12))
    for j in range(2):
        d_az = (n_B[0] * dn_B[1, j] - n_B[1] * dn_B[0, j]) / nxy2
        d_el = dn_B[2, j] / cos_el
        d_angles[j] = g[2] * d_az + g[3] * d_el
    return value, d_p, d_angles


def reach_margin(
    grid_r, grid_h, grid_b, grid_e, values, p_W, elevation, azimuth, p_WB0, R_WB, axis_W,
    travel_lo, travel_hi, samples,
):  # fmt: skip
    """The map's margin (m, > 0 reachable) of a hit with the face centre at p_W and the
    normal at (elevation, azimuth) in W, for an arm whose base frame is at (p_WB0, R_WB)
    and moves along axis_W by s ∈ [travel_lo, travel_hi] (a rail; samples = 1 and no
    travel for a fixed base): the best over the carriage positions, searched from
    ``samples`` even ones and refined by halving around the best to 1 cm. Returns the
    margin, its gradient w.r.t. (p_W, elevation, azimuth) (5,) and the best s."""
    ce, se = math.cos(elevation), math.sin(elevation)
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    n_W = np.array([ce * ca, ce * sa, se])
    dn_W = np.zeros((3, 2))
    dn_W[0, 0], dn_W[1, 0], dn_W[2, 0] = -se * ca, -se * sa, ce
    dn_W[0, 1], dn_W[1, 1] = -ce * sa, ce * ca
    best, best_s = -1e9, 0.0
    best_grad = np.zeros(5)
    # The carriage positions: `samples` evenly over the travel, then the two neighbours'
    # halves around the best one, halved again, until the spacing is below 1 cm.
    spacing = (travel_hi - travel_lo) / max(samples - 1, 1)
    k, centre = 0, 0.0
    while True:
        if k < samples:
            s = travel_lo if samples == 1 else travel_lo + spacing * k
        else:
            j = k - samples  # refinement: 0, 1 -> centre -+ spacing
            if j % 2 == 0:
                spacing *= 0.5
                centre = best_s
                if samples == 1 or spacing < 0.01:
                    break
            s = centre + (spacing if j % 2 else -spacing)
            if s < travel_lo or s > travel_hi:
                k += 1
                continue
        k += 1
        p_B = _rotate(R_WB, p_W - p_WB0 - s * axis_W, True)
        value, d_p, d_angles = _margin_at(
            grid_r, grid_h, grid_b, grid_e, values, p_B, R_WB, n_W, dn_W
        )
        if value > best:
            best, best_s = value, s
            best_grad[0:3] = _rotate(R_WB, d_p, False)
            best_grad[3:5] = d_angles
    return best, best_grad, best_s


def reach_margins(
    grid_r, grid_h, grid_b, grid_e, values, points, elevations, azimuths, p_WB0, R_WB,
    axis_W, travel_lo, travel_hi, samples,
):  # fmt: skip
    """:func:`reach_margin` of many hits at once (values only)."""
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        out[i] = reach_margin(
            grid_r, grid_h, grid_b, grid_e, values, points[i], elevations[i], azimuths[i],
            p_WB0, R_WB, axis_W, travel_lo, travel_hi, samples,
        )[0]  # fmt: skip
    return out


# The compiled kernels' signatures (numba's notation); loaded compiled on the first call
# (drake_tt.core.compiled), the other functions above are their callees.
_A1, _A2, _A4 = "f8[::1]", "f8[:, ::1]", "f8[:, :, :, ::1]"
_GRID = f"{_A1}, {_A1}, {_A1}, {_A1}, {_A4}"
_PLACEMENT = f"{_A1}, {_A2}, {_A1}, f8, f8, i8"
SIGNATURES = {
    "reach_margin": f"Tuple((f8, f8[:], f8))({_GRID}, {_A1}, f8, f8, {_PLACEMENT})",
    "reach_margins": f"f8[:]({_GRID}, {_A2}, {_A1}, {_A1}, {_PLACEMENT})",
}
compiled.install(
    globals(),
    ("reach_margin", "reach_margins"),
    SIGNATURES,
    jit_only=("_locate", "_interpolate", "_rotate", "_margin_at"),
)


@dataclass(frozen=True, eq=False)
class CellReach:
    """A cell's reachability: its arm's map placed at the arm's base, with the rail's
    travel when it has one. ``margin(p, elevation, azimuth)`` is the signed distance (m)
    of a hit with the face centre at p and that face normal; > 0 the arm can play it."""

    name: str
    grid: tuple  # (r, h, β, elevation, margins)
    base_position: np.ndarray  # the arm's base frame in W with every joint at zero
    base_rotation: np.ndarray
    axis: np.ndarray  # the rail's direction in W (zeros without a rail)
    travel: tuple[float, float]
    samples: int

    def margin(self, p: np.ndarray, elevation: float, azimuth: float):
        """(margin m, gradient w.r.t. (p, elevation, azimuth), the best carriage position)."""
        return reach_margin(
            *self.grid, np.asarray(p, dtype=float), float(elevation), float(azimuth),
            self.base_position, self.base_rotation, self.axis, self.travel[0],
            self.travel[1], self.samples,
        )  # fmt: skip

    @property
    def arguments(self) -> tuple:
        """The compiled :func:`reach_margin`'s arguments after the hit (grid and placement)."""
        return (
            *self.grid, self.base_position, self.base_rotation, self.axis, self.travel[0],
            self.travel[1], self.samples,
        )  # fmt: skip

    def margins(self, points: np.ndarray, elevations: np.ndarray, azimuths: np.ndarray):
        """The margins of many hits (N × 3 face centres, N elevations and azimuths)."""
        return reach_margins(
            *self.grid, np.ascontiguousarray(points, dtype=float),
            np.ascontiguousarray(elevations, dtype=float),
            np.ascontiguousarray(azimuths, dtype=float), self.base_position,
            self.base_rotation, self.axis, self.travel[0], self.travel[1], self.samples,
        )  # fmt: skip


RAIL_SAMPLE_SPACING = 0.2  # m between the carriage positions a rail's margin is searched from


@lru_cache(maxsize=16)
def _cell_reach(source: str, name: str) -> CellReach | None:
    cell = load_cell(source or name)
    if not cell.reach_map:
        return None
    path = cell.model_path(cell.reach_map)
    if not path.is_file():
        raise CellError(f"cell {cell.label}: reach_map {cell.reach_map!r} is not a file")
    try:
        reach_map = ReachMap.load(path)
    except (OSError, ValueError, KeyError, EOFError) as err:  # not an .npz of a reach map
        raise CellError(
            f"cell {cell.label}: reach_map {cell.reach_map!r} is not a reachability map "
            f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else 'unreadable'})"
        ) from None
    if reach_map.models_sha256 != models_sha256(cell):
        raise CellError(
            f"cell {cell.label}: reach_map {cell.reach_map} was built for other models; "
            "rebuild it with `make reach-map`"
        )
    axis, travel, samples = np.zeros(3), (0.0, 0.0), 1
    if not cell.has_rail:
        # The arm's base is welded to W at the cell's base pose (cell.weld_models): no
        # plant is needed to place the map (building one costs the first plan ~0.1 s).
        X0 = cell.base_pose()
        grid = (reach_map.r, reach_map.h, reach_map.beta, reach_map.elevation, reach_map.margin)
        return CellReach(
            name=cell.name,
            grid=tuple(np.ascontiguousarray(g, dtype=float) for g in grid),
            base_position=np.asarray(X0.translation(), dtype=float).copy(),
            base_rotation=X0.rotation().matrix().copy(),
            axis=axis,
            travel=travel,
            samples=samples,
        )
    from drake_tt.robot.scene import ArmKinematics

    kinematics = ArmKinematics(cell)
    plant, context = kinematics.plant, kinematics.plant.CreateDefaultContext()
    base = plant.GetFrameByName(cell.base_frame, kinematics.robot[-1])
    X0 = base.CalcPoseInWorld(context)
    rails = np.flatnonzero(kinematics.prismatic)
    if rails.size > 1:
        raise CellError(f"cell {cell.label}: a reach map takes at most one linear axis")
    if rails.size == 1:
        i = int(rails[0])
        q = np.zeros(kinematics.num_joints)
        q[i] = 1.0
        plant.SetPositions(context, q)
        axis = base.CalcPoseInWorld(context).translation() - X0.translation()
        travel = (float(kinematics.position_lower[i]), float(kinematics.position_upper[i]))
        samples = int(math.ceil((travel[1] - travel[0]) / RAIL_SAMPLE_SPACING)) + 1
    grid = (reach_map.r, reach_map.h, reach_map.beta, reach_map.elevation, reach_map.margin)
    return CellReach(
        name=cell.name,
        grid=tuple(np.ascontiguousarray(g, dtype=float) for g in grid),
        base_position=X0.translation().copy(),
        base_rotation=X0.rotation().matrix().copy(),
        axis=np.asarray(axis, dtype=float),
        travel=travel,
        samples=samples,
    )


def cell_reach(cell: RobotCell) -> CellReach | None:
    """The cell's placed reachability map (None when the cell has none); one per cell
    file and process."""
    return _cell_reach(cell.source, cell.name)
