r"""The joint torques a plan asks of its drives, against their effort limits.

The feed-forward torque of a planned motion is its inverse dynamics with the planned ground
reaction on the feet (the same law as the replay's feed-forward,
:mod:`walkgen.validation.reference`, here by Pinocchio alone so that ``plan.json`` can report it):

.. math::

    \tau_{ff} = S \Big(\tau^0 - \sum_i J_i(q)^T F_i - J^{rot\,T}_{i,z} M_{z,i}\Big),
    \qquad \tau^0 = \mathrm{RNEA}(q, \dot q, \ddot q) + I_a \ddot q,

with :math:`I_a` the armature (reflected rotor inertia) the replay gives the planned joints. The
root rows of :math:`\tau^0` are the wrench the ground must supply; its force F acts at the plan's
ZMP, split between the soles in double support by :func:`split_ground_reaction`, and in 3D its
free moment :math:`M_z` about the vertical through the ZMP is a couple on the same feet in the same
shares. :math:`J_i` is the translational Jacobian of the point where :math:`F_i` acts (world axes),
:math:`J^{rot}_{i,z}` the foot's angular Jacobian's vertical row, S the selection of the joints.

:func:`effort_report` is what ``plan.json`` records as ``feedforward_effort``: per joint with a
finite effort limit, the peak ``|tau_ff|`` over the plan divided by the limit; a ratio above 1 is
a plan the drives cannot follow even without disturbance (flagged at plan time and again before
the replay, which saturates the actuators at their limits).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from walkgen.geometry import skew


def split_ground_reaction(zmp, sole: np.ndarray, down: np.ndarray) -> tuple[np.ndarray, list]:
    """Shares of the ground reaction carried by each sole and where each acts, at one instant:
    :func:`split_ground_reactions` of one sample (``zmp`` (x, y) or x alone, ``sole`` (2, 3),
    ``down`` (2,)); (share (2,), [point of the left sole, of the right one])."""
    zmp = np.atleast_1d(np.asarray(zmp, dtype=float))
    share, points = split_ground_reactions(zmp[None, :min(zmp.size, 2)], np.asarray(sole)[None], np.asarray(down)[None])
    return share[0], [points[0, 0], points[0, 1]]


def split_ground_reactions(zmp: np.ndarray, sole: np.ndarray, down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shares of the ground reaction carried by each sole and where each acts, at T samples at once.

    ``zmp`` (T, 2) (x, y) [m], or (T, 1) x alone (then only x is considered, as for a planar
    robot); ``sole`` (T, 2, 3) the sole centres, left and right [m]; ``down`` (T, 2) bool.

    One sole down: it carries everything, at the ZMP. Both down: the share of the left sole is
    where the ZMP projects on the segment from the right sole centre to the left one,
    ``(p_r - zmp) . (p_r - p_l) / |p_r - p_l|^2`` clipped to [0, 1] (half each when the centres
    coincide), and both points are the sole centres shifted by the same horizontal vector so
    that the share-weighted centre of pressure is the ZMP. No sole down: nothing (the plan is then
    not consistent; the imbalance shows in the base residual). Returns (share (T, 2), points
    (T, 2, 3) [m]).
    """
    zmp, sole, down = np.asarray(zmp, dtype=float), np.asarray(sole, dtype=float), np.asarray(down, dtype=bool)
    n = zmp.shape[1]
    share = np.zeros(sole.shape[:2])
    points = sole.copy()
    both, one = down.all(axis=1), down.any(axis=1) & ~down.all(axis=1)
    # both down
    left, right = sole[both, 0, :n], sole[both, 1, :n]
    span = right - left  # left -> right
    length2, along = _dot(span, span), _dot(right - zmp[both], span)
    with np.errstate(invalid="ignore", divide="ignore"):
        share_left = np.where(length2 < 1e-12, 0.5, np.clip(along / length2, 0.0, 1.0))
    share[both, 0], share[both, 1] = share_left, 1.0 - share_left
    shift = zmp[both] - (share_left[:, None] * left + (1.0 - share_left)[:, None] * right)
    points[both, :, :n] += shift[:, None, :]
    # one down: all of it there, at the ZMP
    k = np.flatnonzero(one)
    i = np.argmax(down[k], axis=1)
    share[k, i] = 1.0
    points[k, i, :n] = zmp[k]
    return share, points


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise dot products (T,) of x, y (T, n): numpy's stacked matmul, whose rounding is the
    1-D ``x @ y``'s (an elementwise sum's is not, in the last bit)."""
    return (x[:, None, :] @ y[:, :, None])[:, 0, 0]


#: [m] a sole lower than this above the terrain under it is down (the replay's
#: ``ReplayOptions.contact_height``, so that both feed-forwards share the ground reaction alike).
CONTACT_HEIGHT = 1e-5


#: samples batched at once by :func:`feedforward_torques`: bounds what a long walk keeps (the soles'
#: Jacobians, 2 x 6 x nv numbers a sample: 3.6 MB on Talos per batch)
FEEDFORWARD_BATCH = 1000


def feedforward_torques(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, zmp: np.ndarray,
                        terrain=(), armature: float = 0.0) -> np.ndarray:
    """(T, n_joints) feed-forward torques [N m] of the joints (every joint after the root, the
    model's order) of the motion (q, v, a) with the ground reaction at ``zmp`` (T, 2) (x, y) [m],
    shared by the soles that are down: within :data:`CONTACT_HEIGHT` of the tread boxes
    ``terrain`` (:mod:`walkgen.planner.terrain`) or the floor. ``armature`` [kg m^2] is added at
    ``robot.planned_joints``.

    Pinocchio sample by sample (RNEA, the soles' placements and Jacobians), then the ground
    reaction's split and the torques it takes for :data:`FEEDFORWARD_BATCH` samples at once."""
    model = robot.model
    arm = np.zeros(model.nv)
    for name in robot.planned_joints:
        arm[model.joints[model.getJointId(name)].idx_v] = armature
    zmp = np.asarray(zmp, dtype=float)
    batch = _FeedforwardBatch(robot, arm, terrain)
    out = np.zeros((len(q), model.nv - robot.root.nv))
    for lo in range(0, len(q), FEEDFORWARD_BATCH):
        rows = slice(lo, lo + FEEDFORWARD_BATCH)
        out[rows] = batch.torques(q[rows], v[rows], a[rows], zmp[rows])
    return out


class _FeedforwardBatch:
    """:func:`feedforward_torques` of a batch of samples."""

    def __init__(self, robot, armature: np.ndarray, terrain):
        self.robot, self.model, self.arm, self.terrain = robot, robot.model, armature, terrain
        self.data = self.model.createData()
        self.sole_ids = [robot.frame_id(robot.sole_frames[s]) for s in ("left", "right")]

    def torques(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, zmp: np.ndarray) -> np.ndarray:
        # here, not at the top: an import cycle (planner -> planner.api -> planner.effort)
        from walkgen.planner.terrain import ground_height

        model, data, root = self.model, self.data, self.robot.root
        n_h = len(root.horizontal)
        T = len(q)
        tau0 = np.zeros((T, model.nv))
        sole = np.zeros((T, 2, 3))
        J = np.zeros((T, 2, 6, model.nv))  # the soles' Jacobians (world axes at the sole)
        R, o = np.zeros((T, 3, 3)), np.zeros((T, 3))  # the root's last joint: the frame of its rows in rnea
        for k in range(T):
            tau0[k] = pin.rnea(model, data, q[k], v[k], a[k]) + self.arm * a[k]
            pin.computeJointJacobians(model, data, q[k])
            pin.updateFramePlacements(model, data)
            for i, fid in enumerate(self.sole_ids):
                sole[k, i] = data.oMf[fid].translation
                J[k, i] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            oMr = data.oMi[root.n_joints]
            R[k], o[k] = oMr.rotation, oMr.translation
        ground = np.column_stack([ground_height(sole[:, i, :2], self.terrain) for i in range(2)])
        share, pts = split_ground_reactions(zmp[:, :n_h], sole, sole[:, :, 2] - ground < CONTACT_HEIGHT)
        # the root rows as the ground's force and its free moment about the vertical through the ZMP
        point = np.zeros((T, 3))
        point[:, :n_h] = zmp[:, :n_h]
        point[:, 2] = np.mean(sole[:, :, 2], axis=1)
        force, moment_z = root.pinocchio_ground_reaction(tau0, R, o, point)
        tau = tau0
        for i in range(2):
            carried = share[:, i] > 0.0
            # the point pts on the foot: v_p = v_sole + w x (p - sole)
            Jp = J[:, i, :3] - skew(pts[:, i] - sole[:, i]) @ J[:, i, 3:]
            f = share[:, i, None] * force
            correction = (np.swapaxes(Jp, 1, 2) @ f[:, :, None])[:, :, 0]
            tau = np.where(carried[:, None], tau - correction, tau)
            twisted = carried & (moment_z != 0.0)
            tau = np.where(twisted[:, None], tau - J[:, i, 5] * (share[:, i] * moment_z)[:, None], tau)
        return tau[:, root.nv:]


def effort_report(robot, tau_ff: np.ndarray) -> dict:
    """``plan.json``'s ``feedforward_effort``: ``{"peak_over_limit_x": {joint: ratio},
    "joints_over_limit": [joint, ...], "peak_Nm": {joint: N m}}`` for the joints with a finite
    effort limit (:meth:`walkgen.models.robot_file.ReplaySettings.effort_limits`); empty when the
    robot states none."""
    joints = tuple(robot.model.names[1 + robot.root.n_joints:])
    limits = effort_limits_of(robot, joints)
    peak = np.max(np.abs(tau_ff), axis=0) if len(tau_ff) else np.zeros(len(joints))
    ratio = {j: float(p / e) for j, p, e in zip(joints, peak, limits) if np.isfinite(e) and e > 0}
    return {"peak_Nm": {j: float(p) for j, p in zip(joints, peak)},
            "peak_over_limit_x": ratio,
            "joints_over_limit": [j for j, r in ratio.items() if r > 1.0]}


def effort_limits_of(robot, joints) -> np.ndarray:
    """[N m] the effort limit of each of ``joints`` the robot's replay settings give (inf: none)."""
    if robot.replay is None:
        return np.full(len(joints), np.inf)
    return robot.replay.effort_limits(robot.model, joints)
