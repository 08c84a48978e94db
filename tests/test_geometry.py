"""walkgen.geometry against Pinocchio, MuJoCo and finite differences: every batched function equals
its one-matrix library counterpart, exp and log are inverse, the quaternion orders are the
libraries' own."""

from __future__ import annotations

import coal
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from walkgen import geometry as geo
from walkgen.models.terrain import polygon_distance, polygon_distances, rectangles

RNG = np.random.default_rng(17)
# Rotation vectors: generic angles below 3 rad (log3 answers in [0, pi]), small ones (the series
# branches), zero, and 3 rad about each axis.
_DIRS = RNG.normal(size=(20, 3))
PHIS = np.vstack([_DIRS / np.linalg.norm(_DIRS, axis=1, keepdims=True) * RNG.uniform(0.01, 3.0, (20, 1)),
                  1e-6 * RNG.normal(size=(3, 3)), 1e-9 * RNG.normal(size=(2, 3)), np.zeros((1, 3)), 3.0 * np.eye(3)])


def test_gravity_is_pinocchio_default():
    assert -pin.Model().gravity.linear[2] == geo.GRAVITY


@pytest.mark.parametrize("axis,fn", [(0, geo.rotation_x), (1, geo.rotation_y), (2, geo.rotation_z)])
def test_axis_rotations_are_exp3(axis, fn):
    angles = RNG.uniform(-3, 3, 7)
    batch = fn(angles)
    assert batch.shape == (7, 3, 3)
    for a, R in zip(angles, batch):
        e = np.zeros(3)
        e[axis] = a
        assert np.max(np.abs(R - pin.exp3(e))) < 1e-15
        assert np.array_equal(fn(float(a)), R)  # scalar == batched, bit for bit


def test_yaw_pitch_matrix_is_the_product():
    yaw, pitch = RNG.uniform(-3, 3, 9), RNG.uniform(-1.5, 1.5, 9)
    expected = geo.rotation_z(yaw) @ geo.rotation_y(pitch)
    assert np.max(np.abs(geo.yaw_pitch_matrix(yaw, pitch) - expected)) < 1e-15
    assert np.allclose(geo.pitch_angle(geo.rotation_y(pitch)), pitch, atol=1e-15, rtol=0)


def test_skew_is_cross_product_and_pinocchio():
    v, u = RNG.normal(size=(5, 3)), RNG.normal(size=(5, 3))
    S = geo.skew(v)
    assert np.max(np.abs((S @ u[..., None])[..., 0] - np.cross(v, u))) < 1e-15
    assert np.max(np.abs(geo.cross(v, u) - np.cross(v, u))) < 1e-15
    for vk, Sk in zip(v, S):
        assert np.array_equal(Sk, pin.skew(vk))
    assert np.array_equal(S, -np.swapaxes(S, -1, -2))


def test_log3_inverts_exp3_and_matches_pinocchio():
    Rs = np.array([pin.exp3(p) for p in PHIS])
    ours = geo.log3(Rs)
    for phi, R, lg in zip(PHIS, Rs, ours):
        assert np.max(np.abs(lg - pin.log3(R))) < 1e-12
        assert np.max(np.abs(lg - phi)) < 1e-12  # |phi| < pi: log(exp(phi)) = phi
    assert np.array_equal(geo.log3(Rs[3]), ours[3])  # one matrix == its row of the batch


def test_exp3_quaternion_is_pinocchio_exp3():
    quats = geo.exp3_quaternion(PHIS)
    assert np.max(np.abs(np.linalg.norm(quats, axis=-1) - 1.0)) < 1e-15
    mats = geo.quaternion_matrix(quats)
    for phi, R in zip(PHIS, mats):
        assert np.max(np.abs(R - pin.exp3(phi))) < 1e-14
    assert np.max(np.abs(geo.log3(mats) - PHIS)) < 1e-12


def test_jlog3_matches_pinocchio_and_finite_differences():
    ours = geo.jlog3(PHIS)
    for phi, J in zip(PHIS, ours):
        assert np.max(np.abs(J - pin.Jlog3(pin.exp3(phi)))) < 1e-12
    # d log(R exp(eps)) / d eps by central differences, at a generic rotation
    phi, h = PHIS[0], 1e-6
    R = pin.exp3(phi)
    fd = np.column_stack([(pin.log3(R @ pin.exp3(h * e)) - pin.log3(R @ pin.exp3(-h * e))) / (2 * h)
                          for e in np.eye(3)])
    assert np.max(np.abs(fd - ours[0])) < 1e-8


def test_quaternion_orders_are_pinocchio_and_mujoco():
    phi = PHIS[:6]
    xyzw = geo.exp3_quaternion(phi)
    wxyz = geo.xyzw_to_wxyz(xyzw)
    assert np.array_equal(geo.wxyz_to_xyzw(wxyz), xyzw)
    for q, qm, p in zip(xyzw, wxyz, phi):
        assert np.max(np.abs(pin.Quaternion(q).toRotationMatrix() - pin.exp3(p))) < 1e-14  # coeffs() order
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, qm)  # MuJoCo reads (w, x, y, z)
        assert np.max(np.abs(mat.reshape(3, 3) - pin.exp3(p))) < 1e-14


def test_matrix_quaternion_round_trip():
    Rs = np.array([pin.exp3(p) for p in PHIS])
    one = geo.matrix_quaternion(Rs[0])
    assert np.max(np.abs(one - pin.Quaternion(Rs[0]).coeffs())) < 1e-15
    stack = Rs[:28].reshape(2, 14, 3, 3)  # any leading shape
    back = geo.quaternion_matrix(geo.matrix_quaternion(stack))
    assert np.max(np.abs(back - stack)) < 1e-14


def test_quaternion_product_composes_rotations():
    a, b = geo.exp3_quaternion(PHIS[:10]), geo.exp3_quaternion(PHIS[10:20])
    ab = geo.quaternion_matrix(geo.quaternion_product(a, b))
    assert np.max(np.abs(ab - geo.quaternion_matrix(a) @ geo.quaternion_matrix(b))) < 1e-14
    for qa, qb, q in zip(a, b, geo.quaternion_product(a, b)):
        assert np.max(np.abs(q - (pin.Quaternion(qa) * pin.Quaternion(qb)).coeffs())) < 1e-15


def test_yaw_quaternion_and_rpy():
    yaw = 0.7
    assert np.max(np.abs(geo.quaternion_matrix(geo.yaw_quaternion(yaw)) - geo.rotation_z(yaw))) < 1e-15
    rpy = np.column_stack([RNG.uniform(-3, 3, 8), RNG.uniform(-1.5, 1.5, 8), RNG.uniform(-3, 3, 8)])
    quats = np.array([pin.Quaternion(pin.rpy.rpyToMatrix(r)).coeffs() for r in rpy])
    assert np.max(np.abs(geo.quaternion_rpy(quats) - rpy)) < 1e-12
    for q, r in zip(quats, geo.quaternion_rpy(quats)):
        assert np.max(np.abs(r - pin.rpy.matrixToRpy(pin.Quaternion(q).toRotationMatrix()))) < 1e-12


def _coal_footprint_distance(center_a, yaw_a, size_a, center_b, yaw_b, size_b) -> float:
    """Distance between two rectangles (footprints) as coal's between two boxes standing on them,
    the same height and at the same level (their distance is the footprints')."""
    shapes = []
    for center, yaw, (length, width) in ((center_a, yaw_a, size_a), (center_b, yaw_b, size_b)):
        pose = coal.Transform3s()
        pose.setRotation(geo.rotation_z(float(yaw)))
        pose.setTranslation(np.array([center[0], center[1], 0.0]))
        shapes.append((coal.Box(length, width, 1.0), pose))
    result = coal.DistanceResult()
    coal.distance(*shapes[0], *shapes[1], coal.DistanceRequest(), result)
    return max(result.min_distance, 0.0)


def test_polygon_distances_are_coals_box_distances():
    """The batched separating-axis distance of soles and tread footprints (swing clearance) equals
    coal's GJK distance of the boxes over them, pair by pair, for rectangles apart, touching at a
    corner and overlapping; and the batched answer is each pair's alone."""
    n = 200
    rng = np.random.default_rng(3)
    ca, cb = rng.uniform(-0.4, 0.4, (n, 2)), rng.uniform(-0.4, 0.4, (n, 2))
    ya, yb = rng.uniform(-3.2, 3.2, n), rng.uniform(-3.2, 3.2, n)
    size_a, size_b = (0.22, 0.12), (0.5, 0.3)
    a, b = rectangles(ca, ya, *size_a), rectangles(cb, yb, *size_b)
    batched = polygon_distances(a, b)
    expected = np.array([_coal_footprint_distance(ca[i], ya[i], size_a, cb[i], yb[i], size_b) for i in range(n)])
    apart = expected > 1e-6
    assert 40 < apart.sum() < n - 40  # both cases drawn
    assert np.all(batched[~apart] < 1e-6) and np.all(batched[~apart] >= 0.0)
    assert np.max(np.abs(batched[apart] - expected[apart])) < 1e-9
    # Corner to corner (the nearest points are two corners, not a corner and an edge): the diagonal.
    square = rectangles(np.zeros((1, 2)), np.zeros(1), 1.0, 1.0)
    assert abs(polygon_distance(square[0], square[0] + [1.3, 1.4]) - np.hypot(0.3, 0.4)) < 1e-15
    assert np.array_equal(batched, [polygon_distance(a[i], b[i]) for i in range(n)])
    # One polygon against many (the swing's soles against one tread): the same answers.
    assert np.array_equal(polygon_distances(a, b[0]), [polygon_distance(a[i], b[0]) for i in range(n)])
