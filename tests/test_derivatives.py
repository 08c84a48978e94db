"""Every analytic derivative the planner uses, against finite differences, on every robot.

One helper (``helpers.fd_jacobian``, ``helpers.fd_along_curve``), perturbing on the
configuration manifold, checks for each registered robot:

- Φ_q, the Jacobian of every driving-constraint row: translations, pitch (planar), rotations
  (log3 of the orientation error, 3D), and the posture rows of the held joints;
- γ = p̈_d − J̇q̇ (eq. 13) of every row, including the rotation rows' angular acceleration;
- dA_g·q̇, the centroidal momentum's time variation that the ZMP rows use;
- the ZMP rows (x, and y for a 3D robot): a·q̈ − r is the ZMP error times F_z / (M g), with the
  ZMP taken from the momentum rate directly;
- the sampled-motion ZMP's derivative with respect to the samples' configurations, which the
  whole-horizon Newton's matrix is made of (with a ZMP plane above the ground, as on stairs).
"""

from __future__ import annotations

import zlib

import numpy as np
import pinocchio as pin
import pytest
from helpers import fd_along_curve, fd_jacobian, random_state

from walkgen.geometry import GRAVITY as G
from walkgen.models.registry import ROBOTS, load_robot
from walkgen.planner import WalkDescription
from walkgen.planner.api import make_dae
from walkgen.planner.constraints import PitchRow, PostureRow, RotationRow, TranslationRow
from walkgen.planner.discrete import (
    BodySet,
    discrete_zmp,
    discrete_zmp_derivatives,
    sample_bodies,
    zmp_and_configuration_jacobian,
    zmp_configuration_jacobian,
)
from walkgen.planner.zmp import CentroidalZmp


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def dae(request):
    return make_dae(WalkDescription.for_robot(request.param))


def _rng(dae, salt: int):
    # zlib.crc32, not hash(): str hashes change with every process (PYTHONHASHSEED), and a test's
    # random state must be the same in every run.
    return np.random.default_rng([zlib.crc32(dae.robot.name.encode()), salt])


def test_constraint_jacobian(dae):
    c = dae.constraints
    kinds = {type(r) for r in c.rows}
    assert kinds == ({TranslationRow, PitchRow} if dae.robot.planar else {TranslationRow, RotationRow, PostureRow})
    zero = np.zeros(c.m)

    def phi(q):
        c.at(q)
        return c.residual(q, zero)

    rng = _rng(dae, 1)
    for _ in range(3):
        q, _, _ = random_state(dae.robot, rng)
        c.at(q)
        J = c.jacobian()
        numeric = fd_jacobian(dae.model, phi, q, eps=1e-6)
        scale = max(1.0, np.max(np.abs(numeric)))
        worst = c.row_labels()[int(np.argmax(np.max(np.abs(J - numeric), 1)))]
        assert np.max(np.abs(J - numeric)) < 1e-8 * scale, worst  # achieved 2e-10


def test_gamma(dae):
    """Φ_q q̈ + J̇q̇ is d²/ds² of the constrained features along q(s). Rotation rows measure the
    orientation against the one at s = 0 (where the log's Jacobian is the identity), as at a
    solution of the constraints, where the planner uses γ."""
    c = dae.constraints
    zero = np.zeros(c.m)
    rng = _rng(dae, 2)
    for _ in range(3):
        q0, v, a = random_state(dae.robot, rng)
        c.at(q0)
        R0 = {r.fid: c.data.oMf[r.fid].rotation.copy() for r in c.rows if isinstance(r, RotationRow)}

        def features(q, s, R0=R0):
            c.at(q)
            out = c.residual(q, zero)
            start = 0
            for r in c.rows:
                if isinstance(r, RotationRow):
                    out[start:start + r.size] = pin.log3(R0[r.fid].T @ c.data.oMf[r.fid].rotation)
                start += r.size
            return out

        c.at(q0, v)
        bias = -c.gamma(zero)  # J̇ q̇
        c.at(q0)
        J = c.jacobian()
        start = 0
        for r in c.rows:  # at s = 0 the rotation rows' Jacobian is the frame's angular one
            if isinstance(r, RotationRow):
                J[start:start + r.size] = pin.getFrameJacobian(dae.model, c.data, r.fid, pin.ReferenceFrame.LOCAL)[3:6]
            start += r.size
        first, second = fd_along_curve(dae.model, features, q0, v, a)
        assert np.max(np.abs(J @ v - first)) < 1e-6 * max(1.0, np.max(np.abs(first)))  # achieved 2e-8
        err = np.abs(J @ a + bias - second)
        assert np.max(err) < 1e-6 * max(1.0, np.max(np.abs(second))), c.row_labels()[int(np.argmax(err))]  # 2e-8


def test_the_pitch_rows_bias_is_zero_by_construction(dae):
    """J̇q̇ of a pitch row (planar robots: the base's and the soles' pitch) is identically zero: every
    joint between the world and a planar robot's link turns about y or slides in x-z, so the
    link's angular velocity about y is a sum of joint rates with constant coefficients (its
    Jacobian row is constant) and no velocity product enters its angular acceleration. That is
    why flipping the row's bias term changes nothing (γ of test_gamma holds either way); here it
    is zero exactly at random states, and the Jacobian row the same at each."""
    c = dae.constraints
    pitch = [r for r in c.rows if isinstance(r, PitchRow)]
    assert bool(pitch) == dae.robot.planar  # the 3D robots constrain orientations by RotationRow
    rng = _rng(dae, 6)
    rows = []
    for _ in range(3):
        q, v, _ = random_state(dae.robot, rng)
        c.at(q, v)
        assert np.max(np.abs(v)) > 0.1
        for r in pitch:
            assert np.all(r.bias(dae.model, c.data) == 0.0), r.label
        c.at(q)
        rows.append(c.jacobian()[[k for k, label in enumerate(c.row_labels()) if label.endswith(".pitch")]])
    for J in rows[1:]:
        np.testing.assert_array_equal(J, rows[0])


def test_centroidal_time_variation(dae):
    """dA_g q̇ equals d/ds (A_g(q(s)) q̇(s)) − A_g q̈ along the curve (q̇(s) = v + s a to O(s²))."""
    model, data = dae.model, dae.model.createData()
    rng = _rng(dae, 3)
    for _ in range(3):
        q, v, a = random_state(dae.robot, rng)
        pin.computeCentroidalMapTimeVariation(model, data, q, v)
        analytic = data.Ag @ a + data.dAg @ v
        def h(qs, s, v=v, a=a):
            return pin.computeCentroidalMap(model, model.createData(), qs) @ (v + s * a)

        first, _ = fd_along_curve(model, h, q, v, a, eps=1e-6)
        assert np.max(np.abs(analytic - first)) < 2e-8 * max(1.0, np.max(np.abs(first)))  # achieved 5e-10


def test_zmp_rows(dae):
    """a·q̈ − r = (p_ZMP − p_ref) F_z / (M g), row by row (x; and y in 3D), with p_ZMP from ḣ_g."""
    model = dae.model
    n = 1 if dae.robot.planar else 2
    zmp_rows = CentroidalZmp(model)
    M = pin.computeTotalMass(model)
    rng = _rng(dae, 4)
    for _ in range(3):
        q, v, a = random_state(dae.robot, rng)
        com = pin.centerOfMass(model, model.createData(), q)
        ref = com[:2] + rng.uniform(-0.1, 0.1, 2)
        rows = zmp_rows.rows(q, v, ref, n)
        zmp = zmp_rows.zmp(q, v, a)
        Fz = zmp_rows.momentum_rate()[2] + M * G
        expected = (zmp[:n] - ref[:n]) * Fz / (M * G)
        assert np.allclose(rows.residual(a), expected, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(expected))))
        # ... and the rows are linear in q̈: their q̈-gradient is a.
        da = rng.normal(size=model.nv)
        assert np.allclose(rows.residual(a + da) - rows.residual(a), rows.A @ da, atol=1e-10)


def test_every_registered_robot_is_checked():
    assert {"paper_biped", "talos"} <= set(ROBOTS)
    for name in ROBOTS:
        assert load_robot(name).model.nv > 0


def test_discrete_zmp_derivative(dae):
    """∂zmp_k/∂q_j of the sampled-motion ZMP (with a ZMP plane) against central differences of
    discrete_zmp, for a sample at each end and one inside, on a short random motion."""
    model, data = dae.model, dae.model.createData()
    bodies = BodySet.of(model)
    rng = _rng(dae, 6)
    T, h = 6, 0.005
    q0, v, a = random_state(dae.robot, rng)  # a smooth motion: |q̈| ~ 1 rad/s², as in a walk
    q = np.array([pin.integrate(model, q0, k * h * v + 0.5 * (k * h) ** 2 * a) for k in range(T)])
    plane = rng.uniform(-0.1, 0.1, T)

    def zmp_of(qs):
        return discrete_zmp(bodies, *sample_bodies(model, qs, bodies), h, plane)

    p, R = sample_bodies(model, q, bodies)
    J = []
    for qk in q:
        pin.computeJointJacobians(model, data, qk)
        J.append(data.J.copy())
    c = bodies.centres(p, R)
    zmp, Gc, Gr = discrete_zmp_derivatives(bodies, c, R, h, plane)
    assert np.max(np.abs(zmp - zmp_of(q))) < 1e-14
    G = zmp_configuration_jacobian(bodies, Gc, Gr, c, np.array(J))
    for j in (0, 2, T - 1):
        def f(qj, j=j):
            qs = q.copy()
            qs[j] = qj
            return zmp_of(qs).ravel()

        # ε small: the ZMP's curvature in q_j is ~(m/(h² F_z))² ~ 1e7 /rad², so ε = 1e-6 would
        # already bias central differences by ~1e-5 relative.
        numeric = fd_jacobian(model, f, q[j], eps=1e-8)  # (T*2, nv), rows (k, x/y)
        analytic = np.zeros((T, 2, model.nv))
        for k in range(T):
            for s in range(3):
                if k + s - 1 == j:
                    analytic[k] += G[k, s]
        scale = max(1.0, np.max(np.abs(numeric)))
        assert np.max(np.abs(analytic.reshape(T * 2, -1) - numeric)) < 1e-6 * scale  # achieved 5e-10 .. 1e-8


def test_batched_constraints_match_node_by_node(dae):
    """DrivingConstraints.evaluate (all nodes at once, from joint placements and data.J) gives
    the per-node residual, Jacobian, χ and S."""
    c = dae.constraints
    rng = _rng(dae, 7)
    qs = np.array([random_state(dae.robot, rng)[0] for _ in range(4)])
    ref = rng.normal(scale=0.1, size=(4, c.m))
    H, J = [], []
    for q in qs:
        c.at(q)
        H.append([M.homogeneous for M in c.data.oMi])
        J.append(c.data.J.copy())
    phi, chi, Jq, S = c.evaluate(qs, np.array(H), ref, np.array(J))
    for k, q in enumerate(qs):
        c.at(q)
        assert np.max(np.abs(phi[k] - c.residual(q, ref[k]))) < 1e-13
        assert np.max(np.abs(Jq[k] - c.jacobian())) < 1e-12
        assert np.max(np.abs(chi[k] - c.independent())) < 1e-15
        assert np.max(np.abs(S[k] - c.independent_jacobian())) < 1e-12


def test_batch_kinematics_is_pinocchios(dae):
    """BatchKinematics (numpy over all nodes) gives data.oMi and data.J of computeJointJacobians,
    and so does its Pinocchio fallback."""
    from walkgen.planner.kinematics import BatchKinematics

    model, data = dae.model, dae.model.createData()
    rng = _rng(dae, 8)
    qs = np.array([random_state(dae.robot, rng, spread=1.0)[0] for _ in range(5)])
    kin = BatchKinematics(model)
    assert kin.vectorised
    H, J = kin(qs)
    Hp, Jp = kin._pinocchio(qs, True)
    for k, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)
        for j in range(model.njoints):
            assert np.max(np.abs(H[k, j] - data.oMi[j].homogeneous)) < 1e-13
        assert np.max(np.abs(J[k] - data.J)) < 1e-13
    assert np.max(np.abs(H - Hp)) < 1e-13 and np.max(np.abs(J - Jp)) < 1e-13


def test_chunked_zmp_jacobian_is_the_whole():
    """zmp_and_configuration_jacobian (chunks of nodes, as the solver uses it) equals the
    derivatives computed over all nodes at once, chunk borders and folded ends included."""
    robot = load_robot("talos")
    model = robot.model
    bodies = BodySet.of(model)
    rng = np.random.default_rng(9)
    q0, v, a = random_state(robot, rng)
    T, h = 11, 0.005
    q = np.array([pin.integrate(model, q0, k * h * v + 0.5 * (k * h) ** 2 * a) for k in range(T)])
    p, R = sample_bodies(model, q, bodies)
    c = bodies.centres(p, R)
    J = []
    data = model.createData()
    for qk in q:
        pin.computeJointJacobians(model, data, qk)
        J.append(data.J.copy())
    J = np.array(J)
    plane = rng.uniform(-0.1, 0.1, T)
    zmp, Gc, Gr = discrete_zmp_derivatives(bodies, c, R, h, plane)
    whole = zmp_configuration_jacobian(bodies, Gc, Gr, c, J, chunk=T)
    zmp2, chunked = zmp_and_configuration_jacobian(bodies, c, R, J, h, plane, chunk=4)
    assert np.array_equal(zmp, zmp2)
    assert np.max(np.abs(chunked - whole)) <= 1e-12 * np.max(np.abs(whole))


def test_lumped_bodies_are_the_same_sampled_zmp_and_jacobian(dae):
    """With the held joints at their posture, BodySet.lumped (each held subtree as four bodies on
    the joint that carries it) gives the ZMP of discrete_zmp and its configuration Jacobian on the
    columns that move bodies, the held joints' columns zero, and BatchKinematics skipping the
    rigid joints gives every other joint's placement and Jacobian column bit for bit."""
    from walkgen.planner.kinematics import BatchKinematics

    robot, model = dae.robot, dae.model
    held = [model.getJointId(n) for n in robot.posture_joints]
    full, lumped = BodySet.of(model), BodySet.lumped(model, held, robot.q_neutral)
    rigid = BodySet.rigid_joints(model, held)
    rng = _rng(dae, 10)
    T, h = 6, 0.005
    q0, v, a = random_state(robot, rng)
    q = np.array([pin.integrate(model, q0, k * h * v + 0.5 * (k * h) ** 2 * a) for k in range(T)])
    iq = [model.joints[j].idx_q for j in rigid]
    q[:, iq] = robot.q_neutral[iq]
    plane = rng.uniform(-0.1, 0.1, T)
    H, J = BatchKinematics(model)(q)
    Hs, Js = BatchKinematics(model, skip=rigid)(q)
    kept = [j for j in range(model.njoints) if j not in rigid]
    assert np.array_equal(Hs[:, kept], H[:, kept]) and np.all(np.isnan(Hs[:, list(rigid)]))
    cols = lumped.moving_columns
    assert np.array_equal(Js[..., cols], J[..., cols])
    out = []
    for bodies, Hb_all, Jb in ((full, H, J), (lumped, Hs, Js)):
        Hb = Hb_all[:, list(bodies.joint_ids)]
        out.append(zmp_and_configuration_jacobian(bodies, bodies.centres(Hb[..., :3, 3], Hb[..., :3, :3]),
                                                  Hb[..., :3, :3], Jb, h, plane))
    (zmp, G), (zmp_l, G_l) = out
    # round-off of central differences / h²: 1e-13 achieved where the ZMP is under the robot, 3e-13
    # relative at the random motion's mirrored ends (ZMP 10 m away)
    assert np.max(np.abs(zmp_l - zmp)) <= 1e-12 * max(1.0, np.max(np.abs(zmp)))
    scale = np.max(np.abs(G))
    assert np.max(np.abs(G_l[..., cols] - G[..., cols])) <= 1e-12 * scale
    assert not np.any(G_l[..., np.setdiff1d(np.arange(model.nv), cols)])
    assert len(lumped.mass) == len(full.mass) - (len(rigid) + 1 - 4 if rigid else 0)  # Talos 33 -> 16
    assert np.isclose(lumped.mass.sum(), full.mass.sum(), rtol=1e-14)
