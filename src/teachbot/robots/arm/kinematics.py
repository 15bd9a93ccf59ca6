"""Analytic forward and inverse kinematics of the OpenMANIPULATOR-X (Deep RL for Robotic Manipulation §2.2.1-2.2.2), numpy, vectorised.

Forward kinematics is the product of the joint transforms H = A_1(q_1) ... A_4(q_4) (§2.2.1)
written out in closed form. Joint 1 turns the arm plane about z; joints 2-4 are parallel pitch
joints, so in the arm plane (radial distance rho from the joint-1 axis, height h) the chain is a
planar 3-link arm with pitch angles a = q2, b = q2 + q3, c = q2 + q3 + q4 (the tool pitch)::

    rho = 0.024 cos a + 0.128 sin a + 0.124 cos b + 0.126 cos c
    h   = 0.0955 - 0.024 sin a + 0.128 cos a - 0.124 sin b - 0.126 sin c
    x, y, z = 0.012 + rho cos q1, rho sin q1, h

Inverse kinematics (§2.2.2) of a position target: the arm has one redundant DOF (the tool pitch
c; the thesis's reward ignores orientation). For every candidate pitch on a grid, base branch
(reach forward, or turn by pi and reach over backwards) and elbow branch, the remaining 2-link
problem is solved in closed form, so every returned solution reaches the target exactly
(|FK(IK(p)) - p| ~ 1e-16). Among the solutions inside the joint ranges whose wrist and elbow stay
above the table, the one closest to a reference configuration (default: home, all zeros) is
returned. Only the choice among solutions is discretised, not the solution itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from teachbot.robots.arm.model import (
    J1_POS,
    J2_OFFSET,
    J3_OFFSET,
    J4_OFFSET,
    JOINT_HIGH,
    JOINT_LOW,
    TOOL_OFFSET,
)

X0 = J1_POS[0]  # joint-1 axis offset along x [m]
H0 = J1_POS[2] + J2_OFFSET[2]  # joint-2 height [m]
L1X, L1Z = J3_OFFSET[0], J3_OFFSET[2]  # joint 2 -> joint 3
L1 = float(np.hypot(L1X, L1Z))
ALPHA0 = float(np.arctan2(L1Z, L1X))  # elevation of link 2 at q2 = 0
L2 = J4_OFFSET[0]
L3 = TOOL_OFFSET


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _fk_points(q: Any, xp: Any) -> Any:
    """The chain of :func:`fk_points` for an array module ``xp`` (numpy, or torch: differentiable)."""
    q1, a = q[..., 0], q[..., 1]
    b = a + q[..., 2]
    c = b + q[..., 3]
    rho3 = L1X * xp.cos(a) + L1Z * xp.sin(a)
    h3 = H0 - L1X * xp.sin(a) + L1Z * xp.cos(a)
    rho4, h4 = rho3 + L2 * xp.cos(b), h3 - L2 * xp.sin(b)
    rho5, h5 = rho4 + L3 * xp.cos(c), h4 - L3 * xp.sin(c)
    rho = xp.stack([xp.zeros_like(a), rho3, rho4, rho5], axis=-1)
    h = xp.stack([xp.full_like(a, H0), h3, h4, h5], axis=-1)
    c1, s1 = xp.cos(q1)[..., None], xp.sin(q1)[..., None]
    return xp.stack([X0 + rho * c1, rho * s1, h], axis=-1)


def fk_points(q: np.ndarray) -> np.ndarray:
    """World positions of joint 2, joint 3, joint 4 and the tool for joint angles q (..., 4) -> (..., 4, 3)."""
    return _fk_points(np.asarray(q, dtype=np.float64), np)


def fk_points_torch(q: Any) -> Any:
    """:func:`fk_points` for a torch tensor q (..., 4) -> (..., 4, 3), differentiable, in q's dtype
    and device (a planner's cost of predicted joint states)."""
    import torch

    return _fk_points(q, torch)


def fk(q: np.ndarray) -> np.ndarray:
    """Tool-centre position (..., 3) for joint angles q (..., 4) [rad]."""
    q = np.asarray(q, dtype=np.float64)
    q1, a = q[..., 0], q[..., 1]
    b = a + q[..., 2]
    c = b + q[..., 3]
    rho = L1X * np.cos(a) + L1Z * np.sin(a) + L2 * np.cos(b) + L3 * np.cos(c)
    h = H0 - L1X * np.sin(a) + L1Z * np.cos(a) - L2 * np.sin(b) - L3 * np.sin(c)
    return np.stack([X0 + rho * np.cos(q1), rho * np.sin(q1), h], axis=-1)


def _candidates(p: np.ndarray, n_pitch: int) -> tuple[np.ndarray, ...]:
    """Closed-form solutions for targets p (N, 3) as components q1..q4 of shape (N, 2 base, 2 elbow, M),
    plus the heights of joints 3 and 4. Candidates out of the 2-link reach are NaN."""
    dx, dy, h = p[:, 0] - X0, p[:, 1], p[:, 2] - H0
    r = np.hypot(dx, dy)
    yaw = np.arctan2(dy, dx)
    q1 = _wrap(yaw[:, None] + np.array([0.0, np.pi]))  # forward / turned by pi, reaching over backwards
    rho = r[:, None] * np.array([1.0, -1.0])  # (N, 2)
    c = np.linspace(-np.pi, np.pi, n_pitch, endpoint=False)  # tool pitch grid
    wr = rho[:, :, None] - L3 * np.cos(c)  # wrist (joint 4) relative to joint 2, (N, 2, M)
    wh = h[:, None, None] + L3 * np.sin(c)
    cos_g = (wr**2 + wh**2 - L1**2 - L2**2) / (2 * L1 * L2)
    with np.errstate(invalid="ignore"):
        g0 = np.arccos(cos_g)  # NaN where out of reach
    g = np.stack([g0, -g0], axis=2)  # elbow branches (N, 2, 2, M); g = e2 - e1 (link elevations)
    e1 = np.arctan2(wh, wr)[:, :, None, :] - np.arctan2(L2 * np.sin(g), L1 + L2 * np.cos(g))
    a = ALPHA0 - e1  # q2 (elevation of link 2 is ALPHA0 - q2)
    b = -(e1 + g)  # q2 + q3
    q2, q3, q4 = _wrap(a), _wrap(b - a), _wrap(c - b)
    q1 = np.broadcast_to(q1[:, :, None, None], q2.shape)
    z3 = H0 + L1 * np.sin(e1)
    z4 = z3 - L2 * np.sin(b)
    return q1, q2, q3, q4, z3, z4


def ik_candidates(p: np.ndarray, n_pitch: int = 181) -> np.ndarray:
    """All closed-form solutions for targets p (N, 3): joint angles (N, 2 base, 2 elbow, n_pitch, 4).

    Unsolvable candidates (wrist out of the 2-link reach) are NaN; joint limits are not applied.
    """
    p = np.atleast_2d(np.asarray(p, dtype=np.float64))
    return np.stack(_candidates(p, n_pitch)[:4], axis=-1)


def ik(
    p: np.ndarray, q_ref: np.ndarray | None = None, n_pitch: int = 181, min_height: float = 0.005
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles reaching tool positions p (N, 3) or (3,): returns (q (N, 4) or (4,), ok (N,) or ()).

    ok is False where p is below ``min_height`` [m] or no solution inside the joint ranges keeps
    joints 3 and 4 above it (the table);
    q is then NaN. Among feasible solutions the one nearest to ``q_ref`` (default zeros) wins.
    """
    single = np.asarray(p).ndim == 1
    p2 = np.atleast_2d(np.asarray(p, dtype=np.float64))
    n = p2.shape[0]
    comps = _candidates(p2, n_pitch)
    ref = np.broadcast_to(np.zeros(4) if q_ref is None else np.asarray(q_ref, dtype=np.float64), (n, 4))
    with np.errstate(invalid="ignore"):
        ok = (comps[4] >= min_height) & (comps[5] >= min_height) & (p2[:, 2, None, None, None] >= min_height)
        cost = np.zeros(comps[0].shape)
        for j in range(4):
            qj = comps[j]
            ok &= (qj >= JOINT_LOW[j] - 1e-9) & (qj <= JOINT_HIGH[j] + 1e-9)
            cost += _wrap(qj - ref[:, j, None, None, None]) ** 2
    flat = np.where(ok, cost, np.inf).reshape(n, -1)
    best = np.argmin(flat, axis=1)
    rows = np.arange(n)
    found = np.isfinite(flat[rows, best])
    q = np.stack([c.reshape(n, -1)[rows, best] for c in comps[:4]], axis=-1)
    q = np.where(found[:, None], q, np.nan)
    return (q[0], found[0]) if single else (q, found)


def reachable(p: np.ndarray, n_pitch: int = 181, min_height: float = 0.005) -> np.ndarray:
    """True where the tool can reach p (N, 3) within the joint ranges (see :func:`ik`)."""
    return ik(np.atleast_2d(p), n_pitch=n_pitch, min_height=min_height)[1]


class WorkspaceError(ValueError):
    """A requested goal lies outside the arm's reachable workspace."""
