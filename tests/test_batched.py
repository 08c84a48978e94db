"""Batched helpers of the whole-horizon solver: the block-by-block solve of the nodes' [Φ_q; S]
systems (walkgen.planner.bvp.BlockSolver) and BatchKinematics.integrate and normalize against
Pinocchio's."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_state

from walkgen.models.registry import ROBOTS
from walkgen.planner import WalkDescription
from walkgen.planner.api import make_dae
from walkgen.planner.bvp import BlockSolver
from walkgen.planner.kinematics import BatchKinematics


def test_block_solve_is_the_whole_solve_on_a_permuted_block_triangular_pattern():
    rng = np.random.default_rng(3)
    n, T = 20, 50
    sizes = [1, 1, 6, 3, 6, 1, 2]  # diagonal blocks, then a random lower part, then permuted
    pattern = np.zeros((n, n), bool)
    at = 0
    for s in sizes:
        pattern[at:at + s, at:at + s] = True
        pattern[at:at + s, :at] |= rng.random((s, at)) < 0.3
        at += s
    rows, cols = rng.permutation(n), rng.permutation(n)
    pattern = pattern[rows][:, cols]
    M = np.where(pattern, rng.normal(size=(T, n, n)), 0.0) + 4.0 * np.eye(n)[rows][:, cols] * pattern
    R = rng.normal(size=(T, n, 3))
    solver = BlockSolver(pattern)
    assert sorted(len(c) for level in solver.levels for _, cs, _ in level for c in cs) == sorted(sizes)
    X = solver.solve(M, R)
    assert np.max(np.abs(X - np.linalg.solve(M, R))) < 1e-10 * np.max(np.abs(X))


def test_singular_block_raises():
    pattern = np.eye(14, dtype=bool)
    pattern[5, :5] = True
    M = np.broadcast_to(np.where(pattern, 1.0, 0.0), (3, 14, 14)).copy()
    M[1, 7, 7] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        BlockSolver(pattern).solve(M, np.ones((3, 14, 1)))


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_jacobian_pattern_holds_every_nonzero_and_the_block_solve_agrees(robot):
    """Entries of [Φ_q; S] outside DrivingConstraints.jacobian_pattern are exactly zero (the block
    solver does not read them), and the block solve equals numpy's on the robot's matrices."""
    dae = make_dae(WalkDescription.for_robot(robot))
    c, rng = dae.constraints, np.random.default_rng(11)
    qs = np.array([random_state(dae.robot, rng)[0] for _ in range(6)])
    H, J = BatchKinematics(dae.model)(qs)
    _, _, Phi_q, S = c.evaluate(qs, H, rng.normal(scale=0.1, size=(6, c.m)), J)
    M = np.concatenate([Phi_q, S], axis=1)
    pattern = c.jacobian_pattern()
    assert not np.any(M[:, ~pattern])
    R = rng.normal(size=(6, dae.model.nv, 3))
    X = BlockSolver(pattern).solve(M, R)
    assert np.max(np.abs(X - np.linalg.solve(M, R))) < 1e-9 * max(1.0, np.max(np.abs(X)))


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_batched_integrate_and_normalize_are_pinocchios(robot):
    import pinocchio as pin

    dae = make_dae(WalkDescription.for_robot(robot))
    model, rng = dae.model, np.random.default_rng(5)
    kin = BatchKinematics(model)
    q = np.array([random_state(dae.robot, rng)[0] for _ in range(8)])
    v = rng.normal(scale=0.5, size=(8, model.nv))
    v[0] *= 1e-7  # the small-angle series
    v[1] = 0.0
    out = kin.integrate(q, v)
    for k in range(8):
        assert np.max(np.abs(out[k] - pin.integrate(model, q[k], v[k]))) < 1e-14
    raw = q + rng.normal(scale=0.05, size=q.shape)
    normal = kin.normalize(raw)
    for k in range(8):
        assert np.max(np.abs(normal[k] - pin.normalize(model, raw[k]))) < 1e-15
