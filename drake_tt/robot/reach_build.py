"""Builds a reachability map (:mod:`drake_tt.robot.reach`) by inverse kinematics at
every node of its grid: ``python -m drake_tt.robot.reach_build --cell kr6 --out FILE``
(``make reach-map``; ~3.5 min on 2 cores for the shipped 135,000-node grid)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from drake_tt.robot.cell import CellError, load_cell
from drake_tt.robot.reach import FAR_M, NORMAL_TOLERANCE, REACHED_M, ReachMap, models_sha256


@dataclass(frozen=True)
class GridSpec:
    """The map's grid: ranges and steps (m, m, deg, deg)."""

    r: tuple[float, float, float] = (0.20, 1.12, 0.04)
    h: tuple[float, float, float] = (0.15, 0.85, 0.05)
    beta_deg: tuple[float, float, float] = (-120.0, 120.0, 10.0)
    elevation_deg: tuple[float, float, float] = (-70.0, 70.0, 10.0)

    def axes(self):
        def axis(lo, hi, step):
            return np.linspace(lo, hi, int(round((hi - lo) / step)) + 1)

        return (
            axis(*self.r),
            axis(*self.h),
            np.radians(axis(*self.beta_deg)),
            np.radians(axis(*self.elevation_deg)),
        )


def _solve_slice(args):
    """IK residuals of one (β, elevation) slice of the grid, swept in r for every h, each
    node started from its neighbour's solution and, when that misses, from home."""
    cell_name, r_axis, h_axis, beta, elevation = args
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from drake_tt.robot.scene import ArmKinematics

    kinematics = _builder_kinematics(cell_name)
    plant, frame = kinematics.plant, kinematics.racket_frame
    context = plant.CreateDefaultContext()
    X_WB = plant.GetFrameByName(kinematics.cell.base_frame, kinematics.robot[-1]).CalcPoseInWorld(
        context
    )
    n_B = np.array(
        [
            math.cos(elevation) * math.cos(beta),
            math.cos(elevation) * math.sin(beta),
            math.sin(elevation),
        ]
    )
    n_W = X_WB.rotation() @ n_B
    home, n = kinematics.home, kinematics.num_joints
    residual = np.full((r_axis.size, h_axis.size), np.inf)
    assert isinstance(kinematics, ArmKinematics)
    for j, h in enumerate(h_axis):
        guess = home
        for i, r in enumerate(r_axis):
            p_W = X_WB @ np.array([r, 0.0, h])
            best, best_q = np.inf, None
            for q0 in (guess, home) if guess is not home else (home,):
                ik = InverseKinematics(plant, with_joint_limits=True)
                ik.AddAngleBetweenVectorsConstraint(
                    frame, [0, 0, 1.0], plant.world_frame(), n_W, 0.0, NORMAL_TOLERANCE
                )
                ik.AddPositionCost(frame, np.zeros(3), plant.world_frame(), p_W, np.eye(3))
                prog = ik.get_mutable_prog()
                prog.AddQuadraticErrorCost(1e-6 * np.eye(n), home, ik.q())
                prog.SetInitialGuess(ik.q(), q0)
                result = Solve(prog)
                if not result.is_success():
                    continue
                q = result.GetSolution(ik.q())
                d = float(np.linalg.norm(kinematics.racket_pose(q).translation() - p_W))
                if d < best:
                    best, best_q = d, q
                if best <= REACHED_M:
                    break
            residual[i, j] = best
            guess = best_q if best_q is not None else home
    return residual


@lru_cache(maxsize=2)
def _builder_kinematics(cell_name: str):
    from drake_tt.robot.scene import ArmKinematics

    return ArmKinematics(load_cell(cell_name))


def signed_margins(residual: np.ndarray, r_axis: np.ndarray, h_axis: np.ndarray) -> np.ndarray:
    """Signed margins from IK residuals, slice by slice (one face normal). Outside, minus
    the distance to the set: the IK residual, or the distance to the nearest reached node
    when that is smaller (the residual of a local minimum can only overestimate it; both
    nodes lie in the plane y_B = 0, so their distance is a 3-D one). Inside, the least
    over unreachable nodes u of (distance to u − u's distance to the set): an estimate of
    how far the face centre is from the set's edge (FAR_M when the slice has none)."""
    R, H = np.meshgrid(r_axis, h_axis, indexing="ij")
    points = np.stack([R.ravel(), H.ravel()], axis=1)
    margin = np.empty_like(residual)
    for b in range(residual.shape[2]):
        for e in range(residual.shape[3]):
            res = residual[:, :, b, e].ravel()
            res = np.where(np.isfinite(res), res, FAR_M)
            inside = res <= REACHED_M
            out = np.full(res.shape, FAR_M)
            if np.any(~inside) and np.any(inside):
                d = np.linalg.norm(points[inside, None, :] - points[None, ~inside, :], axis=2)
                res[~inside] = np.minimum(res[~inside], np.min(d, axis=0))
                out[inside] = np.min(d - res[None, ~inside], axis=1)
            out[~inside] = -res[~inside]
            margin[:, :, b, e] = out.reshape(residual.shape[0:2])
    return np.clip(margin, -FAR_M, FAR_M)


def build_reach_map(cell_name: str, spec: GridSpec = GridSpec(), workers: int = 2) -> ReachMap:
    """Builds the map of a fixed-base cell's arm by inverse kinematics at every node."""
    cell = load_cell(cell_name)
    if cell.has_rail:
        raise CellError(f"cell {cell.label}: build the map on the arm's fixed-base cell")
    r_axis, h_axis, beta_axis, el_axis = spec.axes()
    jobs = [(cell_name, r_axis, h_axis, b, e) for b in beta_axis for e in el_axis]
    started = time.perf_counter()
    if workers > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            slices = pool.map(_solve_slice, jobs, chunksize=4)
    else:
        slices = [_solve_slice(job) for job in jobs]
    residual = np.empty((r_axis.size, h_axis.size, beta_axis.size, el_axis.size))
    for k, res in enumerate(slices):
        residual[:, :, k // el_axis.size, k % el_axis.size] = res
    nodes = residual.size
    print(
        f"{nodes} nodes by inverse kinematics in {time.perf_counter() - started:.1f} s "
        f"({np.mean(residual <= REACHED_M):.1%} reachable)"
    )
    return ReachMap(
        r=r_axis,
        h=h_axis,
        beta=beta_axis,
        elevation=el_axis,
        margin=signed_margins(residual, r_axis, h_axis),
        residual=np.where(residual <= REACHED_M, 0.0, residual),
        models_sha256=models_sha256(cell),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m drake_tt.robot.reach_build",
        description="Builds the reachability map of a fixed-base cell's arm.",
    )
    parser.add_argument("--cell", default="kr6")
    parser.add_argument("--out", required=True, help="the .npz file to write")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    reach_map = build_reach_map(args.cell, workers=args.workers)
    reach_map.save(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
