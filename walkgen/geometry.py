r"""Rotations, quaternions and gravity: the one place walkgen writes them (bottom layer).

Conventions
-----------
- Rotation matrices act on column vectors in world axes; stacks are arrays (..., 3, 3).
- Quaternions are stored **(x, y, z, w)**, Pinocchio's order (``pin.Quaternion.coeffs()``, the
  free-flyer part ``q[3:7]``, plan.csv's ``base_qx .. base_qw``). MuJoCo stores **(w, x, y, z)**
  (``qpos[3:7]``, ``geom_quat``); :func:`xyzw_to_wxyz` and :func:`wxyz_to_xyzw` convert.
- Rotation vectors φ (..., 3) are axis × angle [rad]: :math:`R = \exp([φ]_\times)`,
  :math:`φ = \log R` (the SO(3) exponential and logarithm).

The functions here are batched over leading axes because the planner evaluates every node of a
walk at once (hundreds of samples a Newton iteration, where a Python loop over ``pin.log3`` would
cost more than the rest of the iteration). Where nothing needs a batch, use Pinocchio's own
``pin.exp3``, ``pin.log3``, ``pin.Jlog3``, ``pin.Quaternion`` and ``pin.rpy``; ``tests/test_geometry.py``
checks every batched function here against them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

#: [m/s^2] standard gravity, pointing along -z: Pinocchio's default ``model.gravity`` and the
#: MuJoCo models walkgen builds (``option.gravity = (0, 0, -GRAVITY)``).
GRAVITY = 9.81


# ---------------------------------------------------------------------- elementary rotations
def rotation_x(angle) -> np.ndarray:
    """Rotation about +x by ``angle`` [rad]: (3, 3) for a scalar, (..., 3, 3) for an array."""
    return _axis_rotation(angle, 0)


def rotation_y(angle) -> np.ndarray:
    """Rotation about +y by ``angle`` [rad] (pitch): (3, 3) for a scalar, (..., 3, 3) for an array."""
    return _axis_rotation(angle, 1)


def rotation_z(angle) -> np.ndarray:
    """Rotation about +z by ``angle`` [rad] (yaw): (3, 3) for a scalar, (..., 3, 3) for an array."""
    return _axis_rotation(angle, 2)


def _axis_rotation(angle, axis: int) -> np.ndarray:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]  # the plane the rotation turns: e_i -> c e_i + s e_j
    out = np.zeros(a.shape + (3, 3))
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j] = c, -s
    out[..., j, i], out[..., j, j] = s, c
    return out


def yaw_pitch_matrix(yaw, pitch) -> np.ndarray:
    """R_z(yaw) R_y(pitch), (..., 3, 3), written out: a foot or base turned in the ground plane and
    pitched about its own y axis."""
    yaw, pitch = np.broadcast_arrays(np.asarray(yaw, float), np.asarray(pitch, float))
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    out = np.empty(yaw.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cy * cp, -sy, cy * sp
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = sy * cp, cy, sy * sp
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -sp, 0.0, cp
    return out


def pitch_angle(R: np.ndarray) -> np.ndarray:
    """The angle [rad] about +y of rotations R (..., 3, 3) that turn about y only (a sole or base
    pitch, a planar robot's link): ``atan2(R[0, 2], R[0, 0])``."""
    return np.arctan2(R[..., 0, 2], R[..., 0, 0])


# ---------------------------------------------------------------------- skew, exp, log
def skew(v: np.ndarray) -> np.ndarray:
    """[v]x (..., 3, 3) of vectors v (..., 3): [v]x u = v × u (``pin.skew`` batched)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def log3(R: np.ndarray) -> np.ndarray:
    """SO(3) logarithm (``pin.log3`` batched): rotation vectors (..., 3) of rotation matrices
    (..., 3, 3), angle in [0, π]. θ = acos((tr R - 1) / 2), φ = θ / (2 sin θ) vee(R - Rᵀ), with the
    series 1/2 + θ²/12 below 1e-6 rad. Loses accuracy near θ = π (sin θ -> 0), where walkgen's
    rotations (link turns in one sample, orientation errors) never are."""
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(tr)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    small = angle < 1e-6
    scale = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.sin(np.where(small, 1.0, angle))))
    return vee * scale[..., None]


def jlog3(phi: np.ndarray) -> np.ndarray:
    """``pin.Jlog3`` batched, at rotation vectors phi (..., 3): the inverse of the right Jacobian,
    d log(R exp([ε])) / dε = I + [φ]/2 + (1/θ² - (1 + cos θ) / (2 θ sin θ)) [φ]² (series below 1e-4 rad)."""
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    ts = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0 + theta2 / 720.0,
                    1.0 / ts**2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    out = 0.5 * skew(phi) + coef[..., None, None] * (phi[..., :, None] * phi[..., None, :])  # [φ]² = φφᵀ - θ² I
    diag = 1.0 - coef * theta2
    for i in range(3):
        out[..., i, i] += diag
    return out


def exp3_quaternion(phi: np.ndarray) -> np.ndarray:
    """SO(3) exponential as a unit quaternion (x, y, z, w) (..., 4) of rotation vectors phi (..., 3):
    (sin(θ/2) φ/θ, cos(θ/2)), the series 1/2 - θ²/48 for sin(θ/2)/θ below 1e-4 rad.
    ``quaternion_matrix(exp3_quaternion(φ))`` is ``pin.exp3(φ)``."""
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < 1e-4
    ts = np.where(small, 1.0, theta)
    half = np.where(small, 0.5 - theta2 / 48.0, np.sin(ts / 2.0) / ts)  # sin(θ/2) / θ
    return np.concatenate([half[..., None] * phi, np.cos(theta / 2.0)[..., None]], axis=-1)


# ---------------------------------------------------------------------- quaternions
def xyzw_to_wxyz(quat: np.ndarray) -> np.ndarray:
    """Pinocchio's quaternion order (x, y, z, w) -> MuJoCo's (w, x, y, z), (..., 4)."""
    quat = np.asarray(quat, dtype=float)
    return np.concatenate([quat[..., 3:], quat[..., :3]], axis=-1)


def wxyz_to_xyzw(quat: np.ndarray) -> np.ndarray:
    """MuJoCo's quaternion order (w, x, y, z) -> Pinocchio's (x, y, z, w), (..., 4)."""
    quat = np.asarray(quat, dtype=float)
    return np.concatenate([quat[..., 1:], quat[..., :1]], axis=-1)


def quaternion_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) stored (x, y, z, w)
    (``pin.Quaternion(w, x, y, z).toRotationMatrix()`` batched). Not normalised here: a caller with
    quaternions off the unit sphere (a simulator's, a perturbed one) divides by the norm first."""
    quat = np.asarray(quat, dtype=float)
    if quat.size == 4:  # one quaternion (a replay's, at each sample): the same arithmetic on floats
        x, y, z, w = quat.ravel().tolist()
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        return R.reshape(quat.shape[:-1] + (3, 3))
    x, y, z, w = np.moveaxis(quat, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) (..., 4) of rotation matrices R (..., 3, 3): Pinocchio's
    ``pin.Quaternion(R).coeffs()`` for one matrix, scipy's ``Rotation.as_quat`` for a stack (the
    same rotation; the sign of a quaternion, q or -q, may differ between the two)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2:
        return np.array(pin.Quaternion(R).coeffs())
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(R.shape[:-2] + (4,))


def continuous_quaternions(quat: np.ndarray) -> np.ndarray:
    """A sequence of quaternions (T, 4) with each one's sign chosen nearest the one before
    (q and -q are the same rotation): no jump of sign along a motion, the first kept as given."""
    quat = np.array(quat, dtype=float)
    if len(quat) > 1:
        flips = np.einsum("ij,ij->i", quat[1:], quat[:-1]) < 0
        quat[1:] *= np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)[:, None]
    return quat


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ⊗ b (..., 4) of quaternions (x, y, z, w): the rotation b, then a (matrix ``R(a) R(b)``)."""
    av, aw, bv, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + cross(av, bv),
                           aw * bw - np.sum(av * bv, axis=-1, keepdims=True)], axis=-1)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b (..., 3) of stacks of vectors, written out: ``np.cross`` costs more than the arithmetic
    on the planner's (T, 3) stacks; two single vectors in Python floats (the same IEEE operations,
    a tenth of the time of numpy's on length-3 arrays: the replay's per-sample inverse dynamics)."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        a0, a1, a2 = np.asarray(a).tolist()
        b0, b1, b2 = np.asarray(b).tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def yaw_quaternion(yaw: float) -> np.ndarray:
    """(x, y, z, w) of the rotation about +z by ``yaw`` [rad]."""
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def quaternion_rpy(quat: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw [rad] (Z-Y-X Euler angles, R = R_z(yaw) R_y(pitch) R_x(roll), as
    ``pin.rpy.matrixToRpy``) of unit quaternions (..., 4) stored (x, y, z, w); pitch in [-π/2, π/2]."""
    x, y, z, w = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


__all__ = [
    "GRAVITY", "cross", "exp3_quaternion", "jlog3", "log3", "matrix_quaternion", "pitch_angle", "quaternion_matrix",
    "quaternion_product", "quaternion_rpy", "rotation_x", "rotation_y", "rotation_z", "skew", "wxyz_to_xyzw",
    "xyzw_to_wxyz", "yaw_pitch_matrix", "yaw_quaternion",
]
