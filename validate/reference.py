r"""What the replay tracks: the plan's joint trajectories and the torques that produce them.

A plan is only a CSV of configurations. From it, at every sample k:

* velocities and accelerations by central differences on the configuration manifold
  (:func:`walkgen.planner.discrete.finite_difference_velocity`, ends mirrored, i.e. at rest);
* which soles are on the ground, from their heights by forward kinematics (a sole lower than
  ``contact_height`` above the terrain under it is down); plans made elsewhere need no contact
  columns;
* the planned ground reaction. Its resultant is what the motion needs: with the contact-free
  inverse dynamics :math:`\tau^0 = M(q)\ddot q + b(q, \dot q)` (MuJoCo's ``mj_inverse`` with
  contacts, joint limits and friction loss disabled; equal to Pinocchio's RNEA,
  ``tests/test_mjcf.py``, ``tests/test_validate.py``), the root rows are exactly the
  wrench the ground must supply (the rate of the centroidal momentum plus the weight). Its force
  F (planar root PX -> PZ -> RY: :math:`(\tau^0_x, 0, \tau^0_z)`; free joint: the first three
  rows, world frame) acts at the plan's ZMP (columns ``zmp_x``, and ``zmp_y`` in 3D): all of it
  on the stance sole in single support; in double support split between the soles, the share
  of each from where the ZMP projects on the segment between the sole centres, and both
  application points shifted alike so that their combined centre of pressure is the planned
  ZMP, in x and y. In 3D the root rows also ask for a free moment :math:`M_z` about the vertical
  through the ZMP (the swing leg's yaw momentum); it is applied as a couple on the same feet in
  the same shares. (A planar robot has none.)
* the feed-forward joint torques

  .. math::

      \tau_{ff} = S \Big(\tau^0 - \sum_i J_i(q)^T F_i - J^{rot\,T}_i M_{z,i} e_z\Big),

  with :math:`J_i` the translational Jacobian (``mj_jac``) of the point where :math:`F_i` acts,
  on foot i, :math:`J^{rot}_i` the foot's rotational Jacobian, and S the selection of the
  actuated joints (planar: the six leg joints; a robot read from a URDF: every joint). The root rows of the
  bracket are what is left unbalanced (``base_residual``): zero in force (and in yaw) by
  construction, and in pitch (and roll) the moment by which the plan's ZMP misses the motion's
  own, :math:`F_z (x_{ZMP,plan} - x_{ZMP})`.

:mod:`walkgen.planner.effort` computes the same torques by Pinocchio for ``plan.json``
(``tests/test_validate.py`` checks that the two agree).

This is the feed-forward that worked. ``mj_inverse`` with contacts active does not:
a plan whose soles sit exactly on the floor has zero penetration, where MuJoCo's soft contact
carries no force, so it would put the whole body weight on the joints.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from walkgen.models.terrain import tread_boxes
from walkgen.planner.discrete import finite_difference_velocity
from walkgen.planner.effort import split_ground_reaction, split_ground_reactions  # noqa: F401 (the single form: importable here, as it was)
from walkgen.planner.plan import PlanTable, previous_node
from walkgen.planner.terrain import ground_height
from walkgen.validation.robots import SIDE_ORDER, ReplayRobot, replay_robot


@dataclass(frozen=True)
class ReplayReference:
    """The plan, differentiated and with its ground reaction and feed-forward. Arrays (T, ·)."""

    t: np.ndarray  #: [s] the plan's uniform sample times
    q: np.ndarray  #: (T, nq) configuration, the robot's coordinate order [m, rad]
    v: np.ndarray  #: (T, nv) [m/s, rad/s] (free-flyer: Pinocchio's local-frame twist)
    a: np.ndarray  #: (T, nv) [m/s^2, rad/s^2]
    zmp: np.ndarray  #: (T, 2) planned ZMP (x, y) [m] (columns zmp_x, zmp_y; planar: y = 0)
    sole: np.ndarray  #: (T, 2, 3) planned sole centres, left and right [m]
    contact: np.ndarray  #: (T, 2) bool, planned sole on the ground, left and right
    grf: np.ndarray  #: (T, 2, 3) planned ground force on each foot (world frame) [N]
    grf_point: np.ndarray  #: (T, 2, 3) where it acts [m] (NaN where a foot carries nothing)
    tau_ff: np.ndarray  #: (T, nu) feed-forward torques of the actuated joints [N m]
    base_residual: np.ndarray  #: (T, 3) planar [F_x, F_z, M_y]; (T, 6) 3D [F, M] (world) [N, N m]
    free_moment: np.ndarray = None  #: (T, 2) planned free moment about the vertical on each foot [N m]
    robot: ReplayRobot | None = None  #: the robot-specific parts
    zmp_plane: np.ndarray | None = None  #: (T,) height of the plane the plan's ZMP is taken on [m] (None: 0)
    terrain: tuple = ()  #: the tread boxes (:class:`walkgen.models.terrain.Box`) the plan walks on

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def build_reference(table: PlanTable, robot, mj_model, contact_height: float, terrain=()) -> ReplayReference:
    """Differentiate the plan and compute its planned ground reaction and feed-forward torques.

    ``robot`` is a :class:`~walkgen.validation.robots.ReplayRobot` or the planner's
    :class:`~walkgen.models.robot.Robot` (its registry name picks the replay robot); ``mj_model`` is
    its MuJoCo model (made by that replay robot; contacts are disabled on a copy here);
    ``terrain`` the tread boxes it stands on (:func:`walkgen.models.terrain.tread_boxes`).
    """
    terrain = tuple(tread_boxes(terrain))
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    rr = robot if isinstance(robot, ReplayRobot) else replay_robot(robot)
    rr.attach(mj_model)
    t = np.asarray(table.t, dtype=float)
    q = rr.plan_q(table)
    h = table.dt
    v, a = _velocities(rr, table, q, h)
    zmp = rr.plan_zmp(table)

    m = _copy_for_inverse_dynamics(mj_model)
    d = mujoco.MjData(m)
    foot_body = [m.geom(rr.foot_geoms[s]).bodyid[0] for s in SIDE_ORDER]
    site = [m.site(rr.sole_sites[s]).id for s in SIDE_ORDER]
    dofs = rr.actuated_dofs(m)
    T = t.size
    qpos, qvel, qacc = rr.to_mujoco(q, v, a)  # (T, ·) each
    # the soles where the plan puts them (MuJoCo's kinematics), then who carries what, all samples at once
    sole = np.zeros((T, 2, 3))
    for k in range(T):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        sole[k] = d.site_xpos[site]
    ground = np.column_stack([ground_height(sole[:, i, :2], terrain) for i in range(2)])
    contact = sole[:, :, 2] - ground < contact_height
    share, pts = split_ground_reactions(zmp, sole, contact)
    zmp_point = np.column_stack([zmp[:, 0], zmp[:, 1], np.mean(sole[:, :, 2], axis=1)])
    grf = np.zeros((T, 2, 3))
    free = np.zeros((T, 2))
    point = np.where((share > 0.0)[..., None], pts, np.nan)
    tau_ff = np.zeros((T, dofs.size))
    residual = np.zeros((T, rr.root.nv))
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    for k in range(T):
        d.qpos[:], d.qvel[:], d.qacc[:] = qpos[k], qvel[k], qacc[k]
        mujoco.mj_inverse(m, d)  # runs kinematics and comPos too, as mj_jac needs
        tau = d.qfrc_inverse.copy()
        force, moment_z = rr.ground_reaction(d, tau, zmp_point[k])
        for i in range(2):
            if share[k, i] <= 0.0:
                continue
            grf[k, i] = share[k, i] * force
            mujoco.mj_jac(m, d, jacp, jacr, pts[k, i], foot_body[i])
            tau -= jacp.T @ grf[k, i]
            if moment_z != 0.0:
                free[k, i] = share[k, i] * moment_z
                tau -= jacr[2] * free[k, i]
        tau_ff[k] = tau[dofs]
        residual[k] = rr.root_residual(d, tau)
    plane = table.columns.get("zmp_ref_z")
    return ReplayReference(t=t, q=q, v=v, a=a, zmp=zmp, sole=sole, contact=contact, grf=grf,
                           grf_point=point, tau_ff=tau_ff, base_residual=residual, free_moment=free, robot=rr,
                           zmp_plane=None if plane is None else np.asarray(plane, dtype=float), terrain=terrain)


def _velocities(rr: ReplayRobot, table: PlanTable, q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The plan's velocities and accelerations (central differences). At the first sample a plan from
    rest is at rest (the first row mirrored); a replanned plan starts moving, and its ``plan.json``
    records the node before it (``replan.previous_node``), which gives the first sample's velocity and
    acceleration as the planner had them (replayed from rest instead, a replan of a walk under way
    started with its base stopped, and fell or left the plan)."""
    before = previous_node(table, rr)
    if before is None:
        return finite_difference_velocity(rr.model, q, h)
    v, a = finite_difference_velocity(rr.model, np.vstack([before, q]), h)
    return v[1:], a[1:]


def _copy_for_inverse_dynamics(mj_model):
    """A copy of ``mj_model`` without contacts, joint limits and friction loss: the contact-free
    rigid-body inverse dynamics (passive damping stays: the servo must overcome it too)."""
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    m = copy.deepcopy(mj_model)
    flags = mujoco.mjtDisableBit
    m.opt.disableflags |= flags.mjDSBL_CONTACT | flags.mjDSBL_LIMIT | flags.mjDSBL_FRICTIONLOSS
    return m
