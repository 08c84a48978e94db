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

from walkgen.geometry import cross, exp3_quaternion, quaternion_matrix, quaternion_product, skew

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


class BatchKinematics:
    """``kin(q)`` -> (H (T, njoints, 4, 4), J (T, 6, nv) or None) for configurations q (T, nq)."""

    def __init__(self, model: pin.Model, skip: frozenset = frozenset()):
        """``skip``: joints whose placements are not computed (NaN in H, zero columns in J): joints
        made rigid, whose subtree no constraint reads (:meth:`BodySet.rigid_joints
        <walkgen.planner.discrete.BodySet.rigid_joints>`). Children come after their parents in
        Pinocchio's order, so a skipped joint's subtree must be skipped too."""
        self.model = model
        self.skip = frozenset(int(j) for j in skip)
        if any(int(model.parents[j]) in self.skip and j not in self.skip for j in range(1, model.njoints)):
            raise ValueError("BatchKinematics: a skipped joint's children must be skipped too")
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
        #: the joints skipped and the others (the universe included), as runs of consecutive ids (slices)
        self._skipped_runs = _runs(sorted(self.skip))
        self._computed_runs = _runs([j for j in range(model.njoints) if j not in self.skip])
        #: revolute joints about a coordinate axis: joint id -> (axis index, the two others in cyclic order)
        self._aligned = {j: (a, (a + 1) % 3, (a + 2) % 3) for j, _, _, kind, axis, _, _ in self.joints
                         if kind in ("revolute", "revolute_unbounded")
                         for a in [int(np.argmax(np.abs(axis)))] if np.array_equal(axis, np.eye(3)[a])}
        #: joints placed in their parent without a rotation (Talos: 32 of 33) or without an offset: the
        #: products with the placement's rotation (the identity) or offset (zero) skipped, the same numbers
        self._unrotated = {j for j, _, placement, *_ in self.joints if np.array_equal(placement[:3, :3], np.eye(3))}
        self._unmoved = {j for j, _, placement, *_ in self.joints if not np.any(placement[:3, 3])}
        #: (joint ids, axis indices, v indices) of the revolute joints about a coordinate axis not skipped:
        #: their Jacobian columns (w, p × w) computed together
        aligned = [(j, self._aligned[j][0], iv) for j, *_, iv in self.joints
                   if j in self._aligned and j not in self.skip]
        self._aligned_columns = tuple(np.array([x[i] for x in aligned], dtype=int) for i in range(3))

    def __call__(self, q: np.ndarray, jacobians: bool = True):
        if not self.vectorised:
            return self._pinocchio(q, jacobians)
        model = self.model
        T = q.shape[0]
        # Component-major while recursing: each joint's R (3, 3, T) and p (3, T), so that the column
        # updates of the revolute joints about a coordinate axis (all but the root on the robots here)
        # run on contiguous stacks over the nodes; H, joint-major (njoints, T, 4, 4), is written at the
        # end (Talos, 740 nodes: 2.0 -> 1.1 ms with the placement shortcuts). The same arithmetic as
        # node-major, the same numbers.
        R = {0: np.broadcast_to(np.eye(3)[:, :, None], (3, 3, T))}
        p = {0: np.zeros((3, T))}
        Jt = np.zeros((model.nv, 6, T)) if jacobians else None  # column-major while filling
        for j, parent, placement, kind, axis, iq, iv in self.joints:
            if j in self.skip:
                continue
            PR, Pt = placement[:3, :3], placement[:3, 3]
            Rp, pp = R[parent], p[parent]
            if j in self._aligned:  # (Rp P) R_a(θ): columns i, k turn by θ, column a stays
                c, s = (np.cos(q[:, iq]), np.sin(q[:, iq])) if kind == "revolute" else (q[:, iq], q[:, iq + 1])
                a, i, k = self._aligned[j]
                X = Rp if j in self._unrotated else np.ascontiguousarray((_nodes_first(Rp) @ PR).transpose(1, 2, 0))
                Rj = np.empty((3, 3, T))
                Rj[:, a] = X[:, a]
                Rj[:, i] = c * X[:, i] + s * X[:, k]
                Rj[:, k] = c * X[:, k] - s * X[:, i]
                pj = pp if j in self._unmoved else pp + (_nodes_first(Rp) @ Pt).T
            else:
                Rj_n, pj_n = self._placement(j, kind, axis, iq, PR, Pt, _nodes_first(Rp), pp.T, q)
                if jacobians:
                    self._jacobian_columns(Jt, j, kind, axis, iv, Rj_n, pj_n)
                Rj, pj = np.ascontiguousarray(Rj_n.transpose(1, 2, 0)), np.ascontiguousarray(pj_n.T)
            R[j], p[j] = Rj, pj
        js, axes, ivs = self._aligned_columns
        if jacobians and js.size:  # the revolute joints about a coordinate axis at once: w and p × w
            w = np.stack([R[j][:, a] for j, a in zip(js, axes)]).transpose(0, 2, 1)  # (n, T, 3)
            Jt[ivs, 3:] = w.transpose(0, 2, 1)
            Jt[ivs, :3] = cross(np.stack([p[j] for j in js]).transpose(0, 2, 1), w).transpose(0, 2, 1)
        Hj = np.empty((model.njoints, T, 4, 4))
        for run in self._skipped_runs:  # not computed: NaN
            Hj[run] = np.nan
        for run in self._computed_runs:  # run by run: one strided fill over every joint costs 0.2 ms
            Hj[run, :, 3] = (0.0, 0.0, 0.0, 1.0)
        for j in R:
            Hj[j, :, :3, :3] = R[j].transpose(2, 0, 1)
            Hj[j, :, :3, 3] = p[j].T
        return np.swapaxes(Hj, 0, 1), (np.ascontiguousarray(Jt.transpose(2, 1, 0)) if jacobians else None)

    @staticmethod
    def _placement(j: int, kind: str, axis, iq: int, PR: np.ndarray, Pt: np.ndarray, Rp: np.ndarray,
                   pp: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint j's (R (T, 3, 3), p (T, 3)) from its parent's Rp (T, 3, 3), pp (T, 3), node-major: the
        joints that are not revolute about a coordinate axis (a free-flyer, a prismatic joint, a
        revolute joint about another axis)."""
        if kind in ("revolute", "revolute_unbounded"):
            c, s = (np.cos(q[:, iq]), np.sin(q[:, iq])) if kind == "revolute" else (q[:, iq], q[:, iq + 1])
            K = skew(axis)
            # P R(θ) = P + sin θ (P K) + (1 - cos θ) (P K²): Rodrigues, premultiplied by the placement.
            local = PR + s[:, None, None] * (PR @ K) + (1.0 - c)[:, None, None] * (PR @ K @ K)
            return Rp @ local, pp + Rp @ Pt
        if kind == "prismatic":
            return Rp @ PR, pp + (Rp @ (Pt + q[:, iq, None] * (PR @ axis))[:, :, None])[:, :, 0]
        # free-flyer: xyz, quaternion (x, y, z, w)
        return (Rp @ (PR @ quaternion_matrix(q[:, iq + 3:iq + 7])),
                pp + (Rp @ (Pt + q[:, iq:iq + 3] @ PR.T)[:, :, None])[:, :, 0])

    def jacobians(self, H: np.ndarray) -> np.ndarray:
        """J (T, 6, nv) from placements H (T, njoints, 4, 4) of ``kin(q, False)``: the same numbers as
        ``kin(q, True)``'s J, without the placements again (a sweep that turns out to need them)."""
        if not self.vectorised:
            raise NotImplementedError("joint Jacobians from placements need the vectorised joint types")
        T = H.shape[0]
        Jt = np.zeros((self.model.nv, 6, T))
        R, p = H[..., :3, :3], H[..., :3, 3]
        js, axes, ivs = self._aligned_columns
        if js.size:  # the revolute joints about a coordinate axis at once: their axis w and p × w
            w = H[:, js, :3, axes]  # (n, T, 3): column a of each joint's R
            Jt[ivs, 3:] = w.transpose(0, 2, 1)
            Jt[ivs, :3] = cross(np.swapaxes(p[:, js], 0, 1), w).transpose(0, 2, 1)
        for j, _, _, kind, axis, _, iv in self.joints:
            if j not in self.skip and j not in self._aligned:
                self._jacobian_columns(Jt, j, kind, axis, iv, R[:, j], p[:, j])
        return np.ascontiguousarray(Jt.transpose(2, 1, 0))

    def _jacobian_columns(self, Jt: np.ndarray, j: int, kind: str, axis, iv: int, Rj: np.ndarray,
                          pj: np.ndarray) -> None:
        """Joint j's columns of J (column-major Jt (nv, 6, T)) from its placements Rj (T, 3, 3), pj (T, 3)."""
        if kind in ("revolute", "revolute_unbounded"):
            w = Rj[..., self._aligned[j][0]] if j in self._aligned else Rj @ axis
            Jt[iv, 3:] = w.T
            Jt[iv, :3] = cross(pj, w).T
        elif kind == "prismatic":
            Jt[iv, :3] = (Rj @ axis).T
        else:
            for i in range(3):
                Jt[iv + i, :3] = Jt[iv + 3 + i, 3:] = Rj[:, :, i].T
                Jt[iv + 3 + i, :3] = cross(pj, Rj[:, :, i]).T

    def integrate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``pin.integrate(model, q_k, v_k)`` at every row of q (T, nq), v (T, nv) at once.

        Revolute and prismatic joints add v; unbounded revolute joints turn their (cos, sin) by v;
        a free-flyer moves by exp6(v) in its own frame: the translation by R V(ω) v_lin, the
        quaternion by the quaternion of exp3(ω) on the right. Pinocchio's formulas, so Pinocchio's
        numbers to round-off (``tests/test_batched.py``)."""
        if not self.vectorised:
            return np.array([pin.integrate(self.model, qk, vk) for qk, vk in zip(q, v)])
        out = q.copy()
        for _, _, _, kind, _, iq, iv in self.joints:
            if kind in ("revolute", "prismatic"):
                out[:, iq] += v[:, iv]
            elif kind == "revolute_unbounded":
                c, s, w = q[:, iq], q[:, iq + 1], v[:, iv]
                cw, sw = np.cos(w), np.sin(w)
                c1, s1 = cw * c - sw * s, sw * c + cw * s
                k = (3.0 - (c1 * c1 + s1 * s1)) / 2.0  # Pinocchio's first-order renormalisation
                out[:, iq], out[:, iq + 1] = k * c1, k * s1
            else:  # free-flyer
                quat = q[:, iq + 3:iq + 7]
                lin, w = v[:, iv:iv + 3], v[:, iv + 3:iv + 6]
                theta2 = np.sum(w * w, axis=1)
                theta = np.sqrt(theta2)
                small = theta < 1e-4
                ts = np.where(small, 1.0, theta)
                # V(ω) = I + b [ω] + c [ω]², exp3(ω)'s left Jacobian (series below 1e-4 rad)
                b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
                cc = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (ts - np.sin(ts)) / ts**3)
                wxl = cross(w, lin)
                t_local = lin + b[:, None] * wxl + cc[:, None] * cross(w, wxl)
                out[:, iq:iq + 3] = q[:, iq:iq + 3] + (quaternion_matrix(quat) @ t_local[:, :, None])[:, :, 0]
                out[:, iq + 3:iq + 7] = _normalised(quaternion_product(quat, exp3_quaternion(w)))
        return out

    def normalize(self, q: np.ndarray) -> np.ndarray:
        """``pin.normalize`` at every row of q (T, nq): unit quaternions and (cos, sin) pairs."""
        if not self.vectorised:
            return np.array([pin.normalize(self.model, qk) for qk in q])
        out = q.copy()
        for _, _, _, kind, _, iq, _ in self.joints:
            if kind == "revolute_unbounded":
                out[:, iq:iq + 2] = _normalised(q[:, iq:iq + 2])
            elif kind == "freeflyer":
                out[:, iq + 3:iq + 7] = _normalised(q[:, iq + 3:iq + 7])
        return out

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


def _runs(ids: list) -> list[slice]:
    """Sorted ids as slices of consecutive ones: [0, 1, 2, 5, 6] -> [0:3, 5:7]."""
    out = []
    for j in ids:
        if out and out[-1].stop == j:
            out[-1] = slice(out[-1].start, j + 1)
        else:
            out.append(slice(j, j + 1))
    return out


def _nodes_first(R: np.ndarray) -> np.ndarray:
    """A component-major stack R (3, 3, T) node-major, (T, 3, 3), contiguous: numpy's matmul rounds a
    product on the transposed view differently (the same numbers as the node-major recursion's)."""
    return np.ascontiguousarray(R.transpose(2, 0, 1))


def _normalised(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=1, keepdims=True)
