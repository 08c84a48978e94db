r"""Driving constraints Φ(q, t) = 0 on Pinocchio frames, with Φ_q, Φ_t and γ.

The paper writes the kinematic joints as constraints on Cartesian body coordinates, eq. (6),
and the prescribed motions as driving constraints, eq. (9). In Pinocchio's joint coordinates
the joints hold by construction, so Φ is the driving part alone:

* base height and orientation (the paper's y1 and θ1; in 3D also the base yaw),
* each sole's position and orientation (x4, y4, θ4 and x7, y7, θ7; in 3D also its yaw),
* for a humanoid, the joints not used for walking held at their standing posture.

What is left free are the *independent coordinates* χ = s(q): the base's world x (and y in 3D),
the paper's x1. Eqs. (11)-(13) become

.. math::

    Φ_q \dot q = -Φ_t, \qquad Φ_q \ddot q = γ = \ddot p_d - \dot J \dot q,

where :math:`\dot J \dot q` is the frame's classical acceleration at zero :math:`\ddot q`.

Orientation rows of a 3D robot hold a frame at :math:`R_d(t) = R_z(ψ(t)) R_y(θ)`; their residual
is :math:`\log(R_d^T R)` (LOCAL axes). Their references carry (ψ, θ, 0) in ``pos`` (the target
orientation, not a value to subtract) and, in ``vel`` and ``acc``, the target's angular velocity
and acceleration in its own axes, :math:`R_d^T \dot ψ e_z` and :math:`R_d^T \ddot ψ e_z`: on the
solution (:math:`R = R_d`) these are -Φ_t and the γ term of the rows.

Each kind of row is a class (:class:`ConstraintRow` and its subclasses :class:`TranslationRow`,
:class:`PitchRow`, :class:`RotationRow`, :class:`PostureRow`) that knows its references, residual,
Jacobian and γ term, node by node and at all nodes at once; :class:`DrivingConstraints` stacks
them. A new kind of driving constraint is one subclass.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from walkgen.geometry import jlog3, log3, pitch_angle, yaw_pitch_matrix
from walkgen.models.robot import Robot
from walkgen.planner.gait import GaitReference, Trajectory

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL
AXES = {"x": 0, "y": 1, "z": 2}


class NodeKinematics:
    """Pinocchio's model and data at one node, after :meth:`DrivingConstraints.at`, with each frame's
    LOCAL_WORLD_ALIGNED Jacobian computed once however many rows read it."""

    __slots__ = ("model", "data", "_lwa")

    def __init__(self, model: pin.Model, data: pin.Data):
        self.model, self.data, self._lwa = model, data, {}

    def lwa_jacobian(self, fid: int) -> np.ndarray:
        """The frame's 6 x nv Jacobian in LOCAL_WORLD_ALIGNED axes (linear rows first)."""
        if fid not in self._lwa:
            self._lwa[fid] = pin.getFrameJacobian(self.model, self.data, fid, LWA)
        return self._lwa[fid]


class NodeStack:
    """Frame placements and Jacobians at T nodes at once, from every joint's placement ``H``
    (T, njoints, 4, 4) and, if given, the joint Jacobians ``J`` (T, 6, nv) (world axes, about the
    world origin; :class:`walkgen.planner.kinematics.BatchKinematics`). Each frame is computed once."""

    def __init__(self, H: np.ndarray | None, J: np.ndarray | None, frame_info: dict):
        self.H, self.J, self.frame_info, self._frames = H, J, frame_info, {}
        self.nv = next(iter(frame_info.values()))[2].size  #: the model's velocity dimension

    def columns(self, fid: int) -> np.ndarray:
        """The velocity columns (bool, nv) that move frame ``fid`` (its supporting joints)."""
        return self.frame_info[fid][2] > 0

    def column_index(self, fid: int) -> slice | np.ndarray:
        """:meth:`columns` as an index: a slice where they are one run (the base's, a leg's next to
        the base's; numpy writes and copies a slice faster than a mask), else the mask."""
        cols = np.flatnonzero(self.columns(fid))
        if cols.size and cols[-1] - cols[0] + 1 == cols.size:
            return slice(int(cols[0]), int(cols[-1]) + 1)
        return self.columns(fid)

    def frame(self, fid: int):
        """(p (T, 3), R (T, 3, 3), J (T, 6, nc) or None): the frame's placement and its
        LOCAL_WORLD_ALIGNED Jacobian on its supporting columns only (the others are zero)."""
        if fid not in self._frames:
            parent, Mf, _ = self.frame_info[fid]
            Hf = self.H[:, parent] @ Mf
            pf, Rf = Hf[:, :3, 3], Hf[:, :3, :3]
            Jf = None
            if self.J is not None:
                index = self.column_index(fid)
                Jf = self.J[:, :, index] if isinstance(index, np.ndarray) else self.J[:, :, index].copy()
                # (T, 6, nc) (a copy); linear rows about the frame's origin: v_O - p × ω
                w, px, py, pz = Jf[:, 3:], pf[:, 0, None], pf[:, 1, None], pf[:, 2, None]
                Jf[:, 0] -= py * w[:, 2] - pz * w[:, 1]
                Jf[:, 1] -= pz * w[:, 0] - px * w[:, 2]
                Jf[:, 2] -= px * w[:, 1] - py * w[:, 0]
            self._frames[fid] = (pf, Rf, Jf)
        return self._frames[fid]


class ConstraintRow(ABC):
    """A block of ``size`` driving-constraint rows Φ_i(q, t) = 0: its prescribed references, its
    residual, its Jacobian Φ_q and its J̇ q̇ term (γ = p̈_d - J̇ q̇, eq. 13), one node at a time
    (after :meth:`DrivingConstraints.at`) or at all nodes at once (:meth:`evaluate`)."""

    size: int
    fid: int = -1  #: the Pinocchio frame the rows constrain (-1: none)

    def __init__(self, label: str, fid: int = -1, target: Callable[[np.ndarray], Trajectory] | None = None):
        self.label = label  #: for messages, e.g. "left_sole.xz"
        self.fid, self.target = fid, target

    def references(self, t: np.ndarray) -> Trajectory:
        """Prescribed values, velocities and accelerations at times t: (T, size) each (by default
        the row's ``target(t)``)."""
        return self.target(t)

    @abstractmethod
    def residual(self, q: np.ndarray, data: pin.Data, ref: np.ndarray) -> np.ndarray:
        """Φ_i (size,) at q, from ``data`` after forward kinematics and this block's ``ref`` (size,)."""

    @abstractmethod
    def jacobian(self, kin: NodeKinematics) -> np.ndarray:
        """Φ_q (size, nv) at the node ``kin`` holds."""

    @abstractmethod
    def bias(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J̇ q̇ (size,) after forward kinematics with q̇ and zero q̈."""

    @abstractmethod
    def evaluate(self, nodes: NodeStack, q: np.ndarray, ref: np.ndarray, phi: np.ndarray,
                 jac: np.ndarray | None) -> None:
        """Write Φ_i (T, size) into ``phi`` and, if ``jac`` (T, size, nv) is given, Φ_q into it, at
        the configurations q (T, nq) of ``nodes`` with references ``ref`` (T, size)."""

    def pattern(self, nodes: NodeStack) -> np.ndarray:
        """Where Φ_q (size, nv) can be nonzero (bool), as :meth:`evaluate` writes it: by default the
        columns of the joints that move the row's frame."""
        return np.broadcast_to(nodes.columns(self.fid), (self.size, nodes.nv))


class FrameRow(ConstraintRow):
    """Rows of a frame's LOCAL_WORLD_ALIGNED Jacobian: ``jacobian_rows`` of (v, ω), held at
    ``target(t)``."""

    jacobian_rows: np.ndarray

    def jacobian(self, kin):
        return kin.lwa_jacobian(self.fid)[self.jacobian_rows]

    def _write_jacobian(self, nodes: NodeStack, jac: np.ndarray | None) -> None:
        if jac is not None:
            jac[:, :, nodes.column_index(self.fid)] = nodes.frame(self.fid)[2][:, self.jacobian_rows]


class TranslationRow(FrameRow):
    """A frame origin's world coordinates ``axes`` (0, 1, 2 for x, y, z) [m]."""

    def __init__(self, label: str, fid: int, axes: tuple, target):
        super().__init__(label, fid, target)
        self.axes = np.array(axes, dtype=int)
        self.size = len(self.axes)
        self.jacobian_rows = self.axes

    def residual(self, q, data, ref):
        return data.oMf[self.fid].translation[self.axes] - ref

    def bias(self, model, data):
        return pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).linear[self.axes]

    def evaluate(self, nodes, q, ref, phi, jac):
        phi[:] = nodes.frame(self.fid)[0][:, self.axes] - ref
        self._write_jacobian(nodes, jac)


class PitchRow(FrameRow):
    """The pitch about +y [rad] of a frame that turns about y only (a planar robot's base or sole):
    atan2(R[0, 2], R[0, 0]); its Jacobian is the angular-y row."""

    size = 1
    jacobian_rows = np.array([4])

    def residual(self, q, data, ref):
        R = data.oMf[self.fid].rotation
        return math.atan2(R[0, 2], R[0, 0]) - ref  # pitch_angle, without numpy's per-call cost

    def bias(self, model, data):
        return pin.getFrameClassicalAcceleration(model, data, self.fid, LWA).angular[1:2]

    def evaluate(self, nodes, q, ref, phi, jac):
        phi[:, 0] = pitch_angle(nodes.frame(self.fid)[1]) - ref[:, 0]
        self._write_jacobian(nodes, jac)


class RotationRow(ConstraintRow):
    """A frame's orientation held at R_d(t) = R_z(ψ(t)) R_y(θ): residual log(R_d^T R) (LOCAL axes),
    references (ψ, θ, 0) in ``pos`` (module docstring)."""

    size = 3

    def __init__(self, label: str, fid: int, target: Callable[[np.ndarray], Trajectory]):
        super().__init__(label, fid, target)
        ref0 = target(np.array([0.0])).pos[0]
        #: R_d of the last :meth:`residual` (:meth:`jacobian` linearises about it)
        self.target_matrix = yaw_pitch_matrix(ref0[0], ref0[1])

    def residual(self, q, data, ref):
        self.target_matrix = Rd = yaw_pitch_matrix(ref[0], ref[1])
        return pin.log3(Rd.T @ data.oMf[self.fid].rotation)

    def jacobian(self, kin):
        R = kin.data.oMf[self.fid].rotation
        return pin.Jlog3(self.target_matrix.T @ R) @ pin.getFrameJacobian(kin.model, kin.data, self.fid, LOCAL)[3:6]

    def bias(self, model, data):
        return pin.getFrameClassicalAcceleration(model, data, self.fid, LOCAL).angular

    def evaluate(self, nodes, q, ref, phi, jac):
        _, Rf, Jf = nodes.frame(self.fid)
        target = yaw_pitch_matrix(ref[:, 0], ref[:, 1])  # (T, 3, 3) from each node's (yaw, pitch, 0)
        err = log3(np.swapaxes(target, -1, -2) @ Rf)
        phi[:] = err
        if jac is not None:  # Jlog3 times the LOCAL angular Jacobian R^T J_ang
            jac[:, :, nodes.column_index(self.fid)] = jlog3(err) @ (np.swapaxes(Rf, -1, -2) @ Jf[:, 3:])


class PostureRow(ConstraintRow):
    """Joints held at fixed values (a humanoid's arms, torso, head at their standing posture) [rad]."""

    def __init__(self, label: str, q_index: np.ndarray, v_index: np.ndarray, values: np.ndarray):
        super().__init__(label)
        self.q_index, self.v_index, self.values = np.asarray(q_index), np.asarray(v_index), np.asarray(values)
        self.size = len(self.q_index)

    def references(self, t):
        zero = np.zeros((t.size, self.size))
        return Trajectory(zero + self.values, zero, zero)

    def residual(self, q, data, ref):
        return q[self.q_index] - ref

    def jacobian(self, kin):
        J = np.zeros((self.size, kin.model.nv))
        J[np.arange(self.size), self.v_index] = 1.0
        return J

    def bias(self, model, data):
        return np.zeros(self.size)

    def evaluate(self, nodes, q, ref, phi, jac):
        phi[:] = q[:, self.q_index] - ref
        if jac is not None:
            jac[:, np.arange(self.size), self.v_index] = 1.0

    def pattern(self, nodes):
        out = np.zeros((self.size, nodes.nv), dtype=bool)
        out[np.arange(self.size), self.v_index] = True
        return out


class DrivingConstraints:
    """Φ(q, t) for a robot walking a gait: the rows (:class:`ConstraintRow`) stacked. ``m`` rows;
    Φ_q is m x nv.

    Use :meth:`at` to compute Pinocchio kinematics once per configuration, then read
    :meth:`residual`, :meth:`jacobian` and :meth:`gamma` from it (-Φ_t of the velocity equation
    (11) is ``references(t).vel``).
    """

    def __init__(self, robot: Robot, gait: GaitReference, posture_joints: tuple = ()):
        self.robot = robot
        self.gait = gait
        self.model = robot.model
        # pin.Data(model) is model.createData()'s Data in a quarter of the time (Pinocchio 4.1: 0.3 -> 0.09 ms
        # on Talos, at every walk a replan tries)
        self.data = pin.Data(robot.model)
        w = gait.walk
        fid = robot.frame_id
        base = robot.base_frame
        rows: list[ConstraintRow] = [TranslationRow("base.z", fid(base), (2,), gait.base_height)]
        if robot.planar:
            rows.append(PitchRow("base.pitch", fid(base), gait.base_pitch))
            for side, frame in robot.sole_frames.items():
                rows.append(TranslationRow(f"{frame}.xz", fid(frame), (0, 2),
                                           lambda t, s=side: _select(gait.sole(s, t), (0, 2))))
                rows.append(PitchRow(f"{frame}.pitch", fid(frame), gait.foot_pitch))
        else:
            rows.append(RotationRow("base.rotation", fid(base), lambda t: _orientation(gait.base_yaw(t), w.base_pitch)))
            for side, frame in robot.sole_frames.items():
                rows.append(TranslationRow(f"{frame}.xyz", fid(frame), (0, 1, 2),
                                           lambda t, s=side: _select(gait.sole(s, t), (0, 1, 2))))
                rows.append(RotationRow(f"{frame}.rotation", fid(frame),
                                        lambda t, s=side: _orientation(gait.sole_yaw(s, t), w.foot_pitch)))
            if posture_joints:
                joints = [self.model.joints[self.model.getJointId(n)] for n in posture_joints]
                iq = np.array([j.idx_q for j in joints])
                rows.append(PostureRow("posture", iq, np.array([j.idx_v for j in joints]), robot.q_neutral[iq]))
        self.rows = rows
        starts = np.cumsum([0] + [r.size for r in rows])
        self._slices = [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]
        self.m = int(starts[-1])
        # Independent coordinates χ = s(q): the base's world x (and y).
        self.independent_axes = (0,) if robot.planar else (0, 1)
        self.n_independent = len(self.independent_axes)
        self.base_id = fid(base)
        self._frame_tables()

    def jacobian_pattern(self) -> np.ndarray:
        """Where [Φ_q; S] (m + n_i, nv) can be nonzero, as :meth:`evaluate` forms it: a frame's rows
        on its supporting joints' columns, a posture row on its joint's column (bool)."""
        out = np.zeros((self.m + self.n_independent, self.model.nv), dtype=bool)
        nodes = NodeStack(None, None, self._frame_info)
        for r, rows in zip(self.rows, self._slices):
            out[rows] = r.pattern(nodes)
        out[self.m:] = nodes.columns(self.base_id)
        return out

    def row_labels(self) -> list[str]:
        out = []
        for r in self.rows:
            out += [f"{r.label}[{i}]" for i in range(r.size)] if r.size > 1 else [r.label]
        return out

    def references(self, t) -> Trajectory:
        """Prescribed values, velocities and accelerations of every row at times ``t``: (T, m) each.

        Rotation rows hold (yaw, pitch, 0) of their target orientation in ``pos`` and its angular
        velocity and acceleration in its own axes (module docstring); posture rows hold the
        standing joint values.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        with self.gait.kept_feet():  # the soles' poses once for the base yaw, the soles and their yaws
            refs = [r.references(t) for r in self.rows]
        return Trajectory(*(np.hstack([getattr(tr, f) for tr in refs]) for f in ("pos", "vel", "acc")))

    # ------------------------------------------------------------------ kinematics
    def at(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Compute placements and Jacobians at q (and velocities, zero-q̈ accelerations at v)."""
        m, d = self.model, self.data
        if v is None:
            pin.computeJointJacobians(m, d, q)
        else:
            pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
            pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)

    # ------------------------------------------------------------------ Φ, Φ_q, γ node by node
    def residual(self, q: np.ndarray, ref_pos: np.ndarray) -> np.ndarray:
        """Φ(q, t) after :meth:`at` (q); ``ref_pos`` = ``references(t).pos[k]``. Units: m and rad."""
        out = np.empty(self.m)
        for r, rows in zip(self.rows, self._slices):
            out[rows] = r.residual(q, self.data, ref_pos[rows])
        return out

    def jacobian(self) -> np.ndarray:
        """Φ_q (m x nv) after :meth:`at`."""
        kin = NodeKinematics(self.model, self.data)
        J = np.empty((self.m, self.model.nv))
        for r, rows in zip(self.rows, self._slices):
            J[rows] = r.jacobian(kin)
        return J

    def gamma(self, ref_acc: np.ndarray) -> np.ndarray:
        """γ = p̈_d - J̇ q̇ (eq. 13) after :meth:`at` (q, v); ``ref_acc`` = ``references(t).acc[k]``."""
        return ref_acc - np.concatenate([r.bias(self.model, self.data) for r in self.rows])

    # ------------------------------------------------------------------ all nodes at once
    def evaluate(self, q: np.ndarray, H: np.ndarray, ref_pos: np.ndarray, J: np.ndarray | None = None,
                 t: np.ndarray | None = None):
        """Φ, χ and (if J is given) Φ_q and S = ∂χ/∂q at T configurations at once.

        ``q`` (T, nq); ``H`` (T, njoints, 4, 4) every joint's placement ``data.oMi[j].homogeneous``
        after forward kinematics of q_k; ``ref_pos`` (T, m) = ``references(t).pos``; ``J`` (T, 6, nv)
        ``data.J`` after ``computeJointJacobians`` (world axes, about the world origin). Rotation
        targets come from each node's reference (yaw, pitch, 0), as in :meth:`residual`.
        The same numbers as :meth:`residual`, :meth:`jacobian`, :meth:`independent` and
        :meth:`independent_jacobian` node by node (``tests/test_derivatives.py``), without a Python
        call per row and node. Returns ``(phi (T, m), chi (T, n_i), Phi_q (T, m, nv) | None,
        S (T, n_i, nv) | None)``.
        """
        phi, chi, M = self.evaluate_stacked(q, H, ref_pos, J, t)
        if M is None:
            return phi, chi, None, None
        return phi, chi, M[:, :self.m], M[:, self.m:]

    def evaluate_stacked(self, q: np.ndarray, H: np.ndarray, ref_pos: np.ndarray, J: np.ndarray | None = None,
                         t: np.ndarray | None = None):
        """:meth:`evaluate` with Φ_q and S written into one array: ``(phi, chi, M)``, M = [Φ_q; S]
        (T, m + n_i, nv) (None without J), the Newton matrices of the nodes as they are solved (no
        copy of T x nv x nv numbers to stack them: 8 MB on Talos' 740 nodes)."""
        T, nv = q.shape[0], self.model.nv
        phi = np.empty((T, self.m))
        M = np.zeros((T, self.m + self.n_independent, nv)) if J is not None else None
        nodes = NodeStack(H, J, self._frame_info)
        for r, rows in zip(self.rows, self._slices):
            r.evaluate(nodes, q, ref_pos[:, rows], phi[:, rows], None if M is None else M[:, rows])
        pb, _, Jb = nodes.frame(self.base_id)
        if Jb is not None:
            M[:, self.m:, nodes.column_index(self.base_id)] = Jb[:, self.independent_axes]
        return phi, pb[:, list(self.independent_axes)].copy(), M

    def _frame_tables(self) -> None:
        """Per constrained frame: parent joint, placement in it (4x4), support mask over v."""
        model = self.model
        self._frame_info = {}
        for fid in {r.fid for r in self.rows if r.fid >= 0} | {self.base_id}:
            f = model.frames[fid]
            mask = np.zeros(model.nv)
            for s in model.supports[f.parentJoint]:
                if s > 0:
                    mask[model.joints[s].idx_v:model.joints[s].idx_v + model.joints[s].nv] = 1.0
            self._frame_info[fid] = (f.parentJoint, f.placement.homogeneous, mask)

    # ------------------------------------------------------------------ χ = s(q)
    def independent(self) -> np.ndarray:
        """χ = s(q): base world x (and y) [m], after :meth:`at`."""
        return self.data.oMf[self.base_id].translation[list(self.independent_axes)].copy()

    def independent_jacobian(self) -> np.ndarray:
        """S = ∂s/∂q (n_i x nv)."""
        return pin.getFrameJacobian(self.model, self.data, self.base_id, LWA)[list(self.independent_axes)]

    def independent_bias(self) -> np.ndarray:
        """σ = Ṡ q̇, so that χ̈ = S q̈ + σ, after :meth:`at` (q, v)."""
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.base_id, LWA)
        return acc.linear[list(self.independent_axes)].copy()


def _select(traj: Trajectory, axes) -> Trajectory:
    ax = list(axes)
    return Trajectory(traj.pos[:, ax], traj.vel[:, ax], traj.acc[:, ax])


def _orientation(yaw: Trajectory, pitch: float) -> Trajectory:
    """A rotation row's references for the orientation R_z(yaw(t)) R_y(pitch) (module docstring)."""
    n = yaw.pos.shape[0]
    axis = np.array([-np.sin(pitch), 0.0, np.cos(pitch)])  # R_d^T e_z
    pos = np.column_stack([yaw.pos[:, 0], np.full(n, pitch), np.zeros(n)])
    return Trajectory(pos, yaw.vel[:, :1] * axis, yaw.acc[:, :1] * axis)
