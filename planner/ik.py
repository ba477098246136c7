"""Inverse kinematics of the grasp point: PyBullet's damped least squares with
null-space joint limits, then a refinement that enforces Franka's limits exactly;
and IK along a Cartesian straight line (the approach and the descent).

All queries run in the world's kinematic checker client, so the physics world is
never disturbed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from planner import panda
from planner.world import World


@dataclass(frozen=True)
class IKConfig:
    """Tolerances and effort of :func:`solve_ik`.

    pos_tol : position error accepted (m).
    rot_tol : orientation error accepted (rad, angle of the residual rotation).
    pybullet_iterations : iterations of PyBullet's solver per attempt.
    refine_iterations : damped least-squares steps of the refinement.
    damping : damping of the refinement (larger: slower but steadier near singularities).
    restarts : attempts from random seeds after the given seed fails.
    """

    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    pybullet_iterations: int = 100
    refine_iterations: int = 30
    damping: float = 1e-3
    restarts: int = 6


def rotation_error(q_have: np.ndarray, q_want: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, world frame) taking orientation ``q_have`` to ``q_want``."""
    inv = p.invertTransform((0, 0, 0), q_have)[1]
    _, dq = p.multiplyTransforms((0, 0, 0), q_want, (0, 0, 0), inv)
    axis, angle = p.getAxisAngleFromQuaternion(dq)
    if angle > np.pi:
        angle -= 2 * np.pi
    return np.asarray(axis) * angle


def pose_error(world: World, q: np.ndarray, pos: np.ndarray, orn: np.ndarray) -> tuple[float, float]:
    have_p, have_o = world.grasp_pose_at(q)
    return float(np.linalg.norm(pos - have_p)), float(np.linalg.norm(rotation_error(have_o, orn)))


def _pybullet_ik(world: World, seed: np.ndarray, pos, orn, cfg: IKConfig) -> np.ndarray:
    c, r = world.checker_client, world.checker_robot
    # The fingers stay as the caller set them: they do not move the grasp point, and
    # the collision checks of the solutions (``accept``) use the planned opening.
    world.set_checker_arm(seed)
    lower = [*world.q_min, 0.0, 0.0]
    upper = [*world.q_max, panda.FINGER_OPEN, panda.FINGER_OPEN]
    ranges = [u - lo for u, lo in zip(upper, lower)]
    rest = [*seed, panda.FINGER_OPEN, panda.FINGER_OPEN]
    sol = p.calculateInverseKinematics(
        r, world.grasp_link, list(pos), list(orn), lowerLimits=lower, upperLimits=upper, jointRanges=ranges,
        restPoses=rest, maxNumIterations=cfg.pybullet_iterations, residualThreshold=1e-6, physicsClientId=c,
    )
    return np.array(sol[:7])


def _refine(world: World, q: np.ndarray, pos, orn, cfg: IKConfig) -> tuple[np.ndarray, float, float]:
    """Damped least squares on the full 6-D error, clipped to the limits at every step."""
    c, r = world.checker_client, world.checker_robot
    q = np.clip(q, world.q_min, world.q_max)
    R = np.array(p.getMatrixFromQuaternion(p.getBasePositionAndOrientation(r, physicsClientId=c)[1])).reshape(3, 3)
    for _ in range(cfg.refine_iterations):
        have_p, have_o = world.grasp_pose_at(q)
        e = np.concatenate([np.asarray(pos) - have_p, rotation_error(have_o, orn)])
        ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if ep <= cfg.pos_tol and er <= cfg.rot_tol:
            return q, ep, er
        full = [*q, panda.FINGER_OPEN, panda.FINGER_OPEN]
        lin, ang = p.calculateJacobian(r, world.grasp_link, [0.0, 0.0, 0.0], full, [0.0] * 9, [0.0] * 9,
                                       physicsClientId=c)
        # PyBullet states Jacobians of fixed-base bodies in the base frame.
        J = np.vstack([R @ np.asarray(lin)[:, :7], R @ np.asarray(ang)[:, :7]])
        dq = J.T @ np.linalg.solve(J @ J.T + cfg.damping**2 * np.eye(6), e)
        q = np.clip(q + dq, world.q_min, world.q_max)
    ep, er = pose_error(world, q, np.asarray(pos), orn)
    return q, ep, er


def solve_ik(
    world: World,
    pos,
    orn,
    seed: np.ndarray,
    *,
    rng: np.random.Generator | None = None,
    config: IKConfig = IKConfig(),
    accept=None,
) -> np.ndarray | None:
    """A configuration within Franka's limits putting the grasp point at ``pos`` with
    orientation ``orn`` (quaternion x, y, z, w), or None.

    Starts from ``seed`` (the solution stays near it when possible), then from
    random seeds drawn from ``rng``.  ``accept(q) -> bool`` can reject solutions
    (for example ones in collision); the next attempt is tried then.
    """
    pos = np.asarray(pos, dtype=float)
    seeds = [np.asarray(seed, dtype=float)]
    rng = rng if rng is not None else np.random.default_rng(0)
    for k in range(1 + config.restarts):
        if k >= len(seeds):
            seeds.append(rng.uniform(world.q_min, world.q_max))
        q0 = _pybullet_ik(world, seeds[k], pos, orn, config)
        q, ep, er = _refine(world, q0, pos, orn, config)
        if ep <= config.pos_tol and er <= config.rot_tol and world.within_limits(q):
            if accept is None or accept(q):
                return q
    return None


def cartesian_path(world: World, q_from: np.ndarray, p_from, p_to, orn, *, step: float, max_jump: float,
                   config: IKConfig = IKConfig()) -> np.ndarray | None:
    """IK samples (M, 7) of the Cartesian segment p_from -> p_to at fixed orientation ``orn``,
    from ``q_from`` (at p_from), each seeded by the last.

    Steps of ``step`` (m) are halved (down to 1/16 of it) wherever a joint
    would move more than ``max_jump`` (rad), so the samples trace one
    continuous IK branch; None if that fails or IK does not converge.
    """
    p_from, p_to = np.asarray(p_from, float), np.asarray(p_to, float)
    length = float(np.linalg.norm(p_to - p_from))
    qs, q, u = [q_from], q_from, 0.0
    du0 = min(1.0, step / length) if length > 0 else 1.0
    du = du0
    while u < 1.0 - 1e-12:
        h = min(du, 1.0 - u)
        q_new, ep, er = _refine(world, q, p_from + (p_to - p_from) * (u + h), orn, config)
        if ep > config.pos_tol or er > config.rot_tol or np.abs(q_new - q).max() > max_jump:
            if du <= du0 / 16:
                return None
            du *= 0.5
            continue
        qs.append(q_new)
        q, u = q_new, u + h
        du = min(du0, 2 * du)
    return np.array(qs)
