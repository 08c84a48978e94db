r"""What the replay tracks: the plan's joint trajectories and the torques that produce them.

A plan is only a CSV of configurations. From it, at every sample k:

* velocities and accelerations by central differences (:func:`planner.discrete.finite_difference_velocity`,
  ends mirrored, i.e. at rest);
* which soles are on the ground, from their heights by forward kinematics (a sole lower than
  ``contact_height`` is down); plans made elsewhere need no contact columns;
* the planned ground reaction. Its resultant is what the motion needs: with the contact-free
  inverse dynamics :math:`\tau^0 = M(q)\ddot q + b(q, \dot q)` (MuJoCo's ``mj_inverse`` with
  contacts disabled; equal to Pinocchio's RNEA, ``tests/test_mjcf.py``), the root rows of the
  chain PX -> PZ -> RY are exactly the force the ground must supply,
  :math:`F = (\tau^0_{x}, 0, \tau^0_{z})`. It acts at the plan's ZMP (column ``zmp_x``): all of
  it on the stance sole in single support; in double support it is split between the soles,
  the share of each in proportion to how close the ZMP is to it, and both application points
  shifted alike so that their combined centre of pressure is the planned ZMP;
* the feed-forward joint torques

  .. math::

      \tau_{ff} = S \Big(\tau^0 - \sum_i J_i(q)^T F_i\Big),

  with :math:`J_i` the translational Jacobian (``mj_jac``) of the point where :math:`F_i` acts,
  on foot i, and S the selection of the six leg joints. The root rows of the bracket are what
  is left unbalanced (``base_residual``): zero in x and z by construction, and in pitch the
  moment by which the plan's ZMP misses the motion's own, :math:`F_z (x_{ZMP,plan} - x_{ZMP})`.

This is the feed-forward that worked (issue 3). ``mj_inverse`` with contacts active does not:
a plan whose soles sit exactly on the floor has zero penetration, where MuJoCo's soft contact
carries no force, so it would put the whole body weight on the joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.mjcf import FOOT_GEOMS, SOLE_SITES
from models.robot import Robot
from planner.discrete import finite_difference_velocity
from planner.plan import PlanTable

SIDE_ORDER = ("left", "right")


@dataclass(frozen=True)
class ReplayReference:
    """The plan, differentiated and with its ground reaction and feed-forward. Arrays (T, ·)."""

    t: np.ndarray  #: [s] the plan's uniform sample times
    q: np.ndarray  #: (T, 9) configuration, plan coordinate order [m, rad]
    v: np.ndarray  #: (T, 9) [m/s, rad/s]
    a: np.ndarray  #: (T, 9) [m/s^2, rad/s^2]
    zmp: np.ndarray  #: (T,) planned ZMP x [m] (column zmp_x)
    sole: np.ndarray  #: (T, 2, 3) planned sole centres, left and right [m]
    contact: np.ndarray  #: (T, 2) bool, planned sole on the ground, left and right
    grf: np.ndarray  #: (T, 2, 3) planned ground force on each foot (world frame) [N]
    grf_point: np.ndarray  #: (T, 2, 3) where it acts [m] (NaN where a foot carries nothing)
    tau_ff: np.ndarray  #: (T, 6) feed-forward leg-joint torques [N m]
    base_residual: np.ndarray  #: (T, 3) unbalanced root force/moment [N, N, N m]

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def build_reference(table: PlanTable, robot: Robot, mj_model, contact_height: float) -> ReplayReference:
    """Differentiate the plan and compute its planned ground reaction and feed-forward torques.

    ``mj_model`` is the MuJoCo model of ``robot`` (contacts are disabled on a copy here).
    """
    import mujoco

    t = np.asarray(table.t, dtype=float)
    q = table.q()
    h = table.dt
    v, a = finite_difference_velocity(robot.model, q, h)
    zmp = np.asarray(table.columns["zmp_x"], dtype=float)

    m = _copy_without_contact(mj_model)
    d = mujoco.MjData(m)
    foot_body = [m.geom(FOOT_GEOMS[s]).bodyid[0] for s in SIDE_ORDER]
    site = [m.site(SOLE_SITES[s]).id for s in SIDE_ORDER]
    T = t.size
    sole = np.zeros((T, 2, 3))
    grf = np.zeros((T, 2, 3))
    point = np.full((T, 2, 3), np.nan)
    tau_ff = np.zeros((T, 6))
    residual = np.zeros((T, 3))
    jacp = np.zeros((3, m.nv))
    for k in range(T):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[k], v[k], a[k]
        mujoco.mj_inverse(m, d)  # runs kinematics and comPos too, as mj_jac needs
        tau = d.qfrc_inverse.copy()
        sole[k] = [d.site_xpos[i] for i in site]
        down = sole[k, :, 2] < contact_height
        force = np.array([tau[0], 0.0, tau[1]])
        share, pts = split_ground_reaction(zmp[k], sole[k], down)
        for i in range(2):
            if share[i] <= 0.0:
                continue
            grf[k, i] = share[i] * force
            point[k, i] = pts[i]
            mujoco.mj_jac(m, d, jacp, None, pts[i], foot_body[i])
            tau -= jacp.T @ grf[k, i]
        tau_ff[k] = tau[3:]
        residual[k] = tau[:3]
    contact = sole[:, :, 2] < contact_height
    return ReplayReference(t=t, q=q, v=v, a=a, zmp=zmp, sole=sole, contact=contact, grf=grf,
                           grf_point=point, tau_ff=tau_ff, base_residual=residual)


def split_ground_reaction(zmp_x: float, sole: np.ndarray, down: np.ndarray) -> tuple[np.ndarray, list]:
    """Shares of the ground reaction carried by each sole and where each acts.

    One sole down: it carries everything, at the ZMP. Both down: the share of the left sole is
    ``(x_r - x_zmp) / (x_r - x_l)`` clipped to [0, 1] (half each when the soles are side by
    side), and both points are the sole centres shifted by the same amount so that the
    share-weighted centre of pressure is the ZMP. No sole down: nothing (the plan is then not
    consistent; the imbalance shows in the base residual).
    """
    share = np.zeros(2)
    pts = [sole[0].copy(), sole[1].copy()]
    if down.all():
        span = sole[1, 0] - sole[0, 0]
        share[0] = 0.5 if abs(span) < 1e-6 else float(np.clip((sole[1, 0] - zmp_x) / span, 0.0, 1.0))
        share[1] = 1.0 - share[0]
        shift = zmp_x - (share[0] * sole[0, 0] + share[1] * sole[1, 0])
        for p in pts:
            p[0] += shift
    elif down.any():
        i = int(np.argmax(down))
        share[i] = 1.0
        pts[i][0] = zmp_x
    return share, pts


def _copy_without_contact(mj_model):
    """A copy of ``mj_model`` with contacts disabled (for the contact-free inverse dynamics)."""
    import copy

    import mujoco

    m = copy.deepcopy(mj_model)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return m
