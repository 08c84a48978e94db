"""Forward kinematics and joint Jacobians of many configurations at once, in numpy.

The whole-horizon solver needs every joint's placement and the joint Jacobians at all nodes,
every iteration. Called node by node from Python, Pinocchio's own work is ~2 µs a node but
reading the placements back costs ~0.5 µs a joint; here the same recursion,
oMi[j] = oMi[parent] · jointPlacement[j] · X_j(q_j), runs joint by joint over all nodes at
once. The numbers are Pinocchio's (``tests/test_derivatives.py`` compares them on every robot):
``H[:, j]`` is ``data.oMi[j].homogeneous`` and ``J`` is ``data.J`` after
``pin.computeJointJacobians`` (world axes, about the world origin).

Joint types: revolute (RX, RY, RZ, unaligned, unbounded), prismatic (PX, PY, PZ, unaligned) and
free-flyer. A model with any other joint falls back to Pinocchio node by node.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class BatchKinematics:
    """``kin(q)`` -> (H (T, njoints, 4, 4), J (T, 6, nv) or None) for configurations q (T, nq)."""

    def __init__(self, model: pin.Model):
        self.model = model
        self._data = model.createData()
        self.joints = []  # (j, parent, placement 4x4, kind, axis, idx_q, idx_v)
        self.vectorised = True
        for j in range(1, model.njoints):
            jm = model.joints[j]
            name = jm.shortname()
            kind, axis = None, None
            if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
                kind, axis = "revolute", _AXES[name[-1]]
            elif name in ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"):
                kind, axis = "revolute_unbounded", _AXES[name[-1]]
            elif name == "JointModelRevoluteUnaligned":
                kind, axis = "revolute", np.array(jm.extract().axis, dtype=float)
            elif name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
                kind, axis = "prismatic", _AXES[name[-1]]
            elif name == "JointModelPrismaticUnaligned":
                kind, axis = "prismatic", np.array(jm.extract().axis, dtype=float)
            elif name == "JointModelFreeFlyer":
                kind = "freeflyer"
            else:
                self.vectorised = False
            self.joints.append((j, model.parents[j], model.jointPlacements[j].homogeneous, kind, axis,
                                jm.idx_q, jm.idx_v))

    def __call__(self, q: np.ndarray, jacobians: bool = True):
        if not self.vectorised:
            return self._pinocchio(q, jacobians)
        model = self.model
        T = q.shape[0]
        H = np.empty((T, model.njoints, 4, 4))
        H[:, 0] = np.eye(4)
        J = np.zeros((T, 6, model.nv)) if jacobians else None
        X = np.zeros((T, 4, 4))
        X[:, 3, 3] = 1.0
        for j, parent, placement, kind, axis, iq, iv in self.joints:
            X[:] = 0.0
            X[:, 3, 3] = 1.0
            if kind in ("revolute", "revolute_unbounded"):
                if kind == "revolute":
                    c, s = np.cos(q[:, iq]), np.sin(q[:, iq])
                else:
                    c, s = q[:, iq], q[:, iq + 1]
                K = _skew(axis)
                X[:, :3, :3] = np.eye(3) + s[:, None, None] * K + (1.0 - c)[:, None, None] * (K @ K)
            elif kind == "prismatic":
                X[:, :3, :3] = np.eye(3)
                X[:, :3, 3] = q[:, iq, None] * axis
            else:  # free-flyer: xyz, quaternion (x, y, z, w)
                X[:, :3, 3] = q[:, iq:iq + 3]
                X[:, :3, :3] = _quaternion_matrix(q[:, iq + 3:iq + 7])
            H[:, j] = H[:, parent] @ (placement @ X)
            if jacobians:
                R, p = H[:, j, :3, :3], H[:, j, :3, 3]
                if kind in ("revolute", "revolute_unbounded"):
                    w = R @ axis
                    J[:, 3:, iv] = w
                    J[:, :3, iv] = np.cross(p, w)
                elif kind == "prismatic":
                    J[:, :3, iv] = R @ axis
                else:
                    J[:, :3, iv:iv + 3] = R
                    J[:, 3:, iv + 3:iv + 6] = R
                    J[:, :3, iv + 3:iv + 6] = np.cross(p[:, :, None], R, axis=1)
        return H, J

    def _pinocchio(self, q: np.ndarray, jacobians: bool):
        model, data = self.model, self._data
        T = q.shape[0]
        H = np.empty((T, model.njoints, 4, 4))
        J = np.empty((T, 6, model.nv)) if jacobians else None
        for k in range(T):
            pin.computeJointJacobians(model, data, q[k])
            H[k] = [M.homogeneous for M in data.oMi]
            if jacobians:
                J[k] = data.J
        return H, J


def _quaternion_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) of quaternions (T, 4) as (x, y, z, w), Pinocchio's order."""
    x, y, z, w = quat.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
