"""The shooting program's whole rollout — bounce → hit → racket reset → net plane →
landing, with the Jacobians of every knot w.r.t. the decision vector — as one compiled
(numba) kernel. :meth:`ShootingProgram.rollout_reference` is the numpy/AutoDiff path the
tests hold it to.

The racket reset is written in the face normal directly: the contact matrices commute
with rotations about the normal, so with u = v − v_r, α = k_p/m, e = e_r, k = α m r / I
and c = 1 − k r,
    v' = v_r + (1 − α) u − (1 − α + e)(n·u) n + α r (ω × n),
    ω' = k (n × u) + c ω + (1 − c)(n·ω) n,
which is :func:`drake_tt.core.physics.racket_bounce` for a racket that does not turn.
"""

import math

import numpy as np
from numba import njit

from drake_tt.core.flight_kernels import _mm, _mv, rollout_knots

DECISION = 8  # the layout of drake_tt.planning.ball_types (TAU, ELEVATION, ..., T_FLIGHT)


@njit(cache=True)
def _skew(a):
    out = np.zeros((3, 3))
    out[0, 1], out[0, 2] = -a[2], a[1]
    out[1, 0], out[1, 2] = a[2], -a[0]
    out[2, 0], out[2, 1] = -a[1], a[0]
    return out


@njit(cache=True)
def racket_reset(v, w, elevation, azimuth, v_r, alpha, restitution, k, r):
    """(v', ω') (6,) and its Jacobian (6, 11) w.r.t. (v, ω, elevation, azimuth, v_r)."""
    c = 1.0 - k * r
    ce, se = math.cos(elevation), math.sin(elevation)
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    n = np.array([ce * ca, ce * sa, se])
    dn = np.array([[-se * ca, -ce * sa], [-se * sa, ce * ca], [ce, 0.0]])
    u = v - v_r
    nu = n[0] * u[0] + n[1] * u[1] + n[2] * u[2]
    nw = n[0] * w[0] + n[1] * w[1] + n[2] * w[2]
    eye = np.eye(3)
    nnT = np.outer(n, n)
    sn, sw, su = _skew(n), _skew(w), _skew(u)
    out = np.empty(6)
    out[0:3] = (
        v_r + (1.0 - alpha) * u - (1.0 - alpha + restitution) * nu * n - alpha * r * _mv(sn, w)
    )
    out[3:6] = k * _mv(sn, u) + c * w + (1.0 - c) * nw * n
    G = np.zeros((6, 11))
    dv_du = (1.0 - alpha) * eye - (1.0 - alpha + restitution) * nnT
    G[0:3, 0:3] = dv_du
    G[0:3, 3:6] = -alpha * r * sn
    dv_dn = -(1.0 - alpha + restitution) * (nu * eye + np.outer(n, u)) + alpha * r * sw
    G[0:3, 6:8] = _mm(dv_dn, dn)
    G[0:3, 8:11] = eye - dv_du
    G[3:6, 0:3] = k * sn
    G[3:6, 3:6] = c * eye + (1.0 - c) * nnT
    dw_dn = -k * su + (1.0 - c) * (nw * eye + np.outer(n, w))
    G[3:6, 6:8] = _mm(dw_dn, dn)
    G[3:6, 8:11] = -k * sn
    return out, G


@njit(cache=True)
def _phase(x0, J0, step, d_step_dz, steps, k_d, k_m, g):
    states, phis, d_steps = rollout_knots(x0, step, steps, k_d, k_m, g)
    J = np.empty((steps + 1, 9, DECISION))
    for i in range(steps + 1):
        J[i] = _mm(phis[i], J0) + np.outer(d_steps[i], d_step_dz)
    return states, J


@njit(cache=True)
def rollout(x_bounce, z, hit_steps, net_steps, landing_steps, k_d, k_m, g, alpha, e, k, r):
    """Every knot of the three phases after the bounce and its Jacobian w.r.t. z."""
    unit = np.eye(DECISION)
    hit_states, J_hit_all = _phase(
        x_bounce, np.zeros((9, DECISION)), z[0] / hit_steps, unit[0] / hit_steps, hit_steps,
        k_d, k_m, g,
    )  # fmt: skip
    hit = hit_states[hit_steps]
    J_hit = J_hit_all[hit_steps]
    reset, G = racket_reset(hit[3:6], hit[6:9], z[1], z[2], z[3:6], alpha, e, k, r)
    after = np.empty(9)
    after[0:3] = hit[0:3]
    after[3:9] = reset
    J_after = np.zeros((9, DECISION))
    J_after[0:3] = J_hit[0:3]
    J_after[3:9] = _mm(G[:, 0:6], J_hit[3:9])
    J_after[3:9, 1:6] += G[:, 6:11]
    return_states, J_return = _phase(
        after, J_after, z[6] / net_steps, unit[6] / net_steps, net_steps, k_d, k_m, g
    )
    descent_states, J_descent = _phase(
        return_states[net_steps], J_return[net_steps], (z[7] - z[6]) / landing_steps,
        (unit[7] - unit[6]) / landing_steps, landing_steps, k_d, k_m, g,
    )  # fmt: skip
    return (
        hit_states, J_hit_all, hit, J_hit, after, J_after,
        return_states, J_return, descent_states, J_descent,
    )  # fmt: skip
