r"""The multibody ZMP of a *sampled* motion: the paper's eq. (1)-(2), body by body, on a grid.

A plan is a sequence of configurations q_k at t_k = k h. Its ZMP is defined here exactly as a
person recomputing it from the samples would: forward kinematics of each sample (Pinocchio)
gives every body's centre of mass c_i and orientation R_i; central differences give

.. math::

    \ddot c_{i,k} = (c_{i,k+1} - 2 c_{i,k} + c_{i,k-1}) / h^2, \qquad
    \dot L_{i,k} = (L_{i,k+1/2} - L_{i,k-1/2}) / h,

with :math:`L_{i,k+1/2} = \bar I_{i,k+1/2}\, \log(R_{i,k+1} R_{i,k}^T) / h` the body's spin
momentum at the half step (world inertia averaged over the step; for a planar robot this is
exactly :math:`I_i (θ_{k+1} - 2θ_k + θ_{k-1}) / h^2`). With :math:`f_i = m_i (\ddot c_i + g e_z)`,

.. math::

    x_{ZMP} = \frac{\sum f_{iz} x_i - \sum f_{ix} z_i - \sum \dot L_{iy}}{\sum f_{iz}}, \qquad
    y_{ZMP} = \frac{\sum f_{iz} y_i - \sum f_{iy} z_i + \sum \dot L_{ix}}{\sum f_{iz}},

which is eq. (2) with the rotational-inertia term, for the ground at z = 0. On a horizontal plane
at height :math:`z_0` (stairs: the treads' height, ``plane``), :math:`z_i` becomes
:math:`z_i - z_0`: the ZMP gains :math:`z_0 \sum f_{ix} / \sum f_{iz}` (and the same in y). The whole-horizon solver (``walkgen.planner.bvp``)
drives exactly this quantity to the desired ZMP, so the samples it writes have that ZMP to
round-off; as h -> 0 it converges (at second order) to the centroidal ZMP of ``walkgen.planner.zmp``.
The ends are mirrored (c_{-1} = c_1), which is rest at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from walkgen.planner.zmp import GRAVITY


@dataclass(frozen=True)
class BodySet:
    """The bodies that carry mass: joint ids, masses, centre-of-mass levers, inertias."""

    joint_ids: tuple
    mass: np.ndarray  #: (nb,) [kg]
    lever: np.ndarray  #: (nb, 3) centre of mass in the joint frame [m]
    inertia: np.ndarray  #: (nb, 3, 3) about the centre of mass, joint-frame axes [kg m^2]

    @classmethod
    def of(cls, model: pin.Model) -> "BodySet":
        ids = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
        return cls(tuple(int(j) for j in ids), np.array([model.inertias[j].mass for j in ids]),
                   np.array([model.inertias[j].lever for j in ids]),
                   np.array([model.inertias[j].inertia for j in ids]))

    def sample(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        """(p, R): every body's joint-frame origin and orientation from ``data.oMi`` after forward
        kinematics, (nb, 3) and (nb, 3, 3). :meth:`centres` turns stacks of them into centres of mass."""
        oMi = data.oMi
        return (np.array([oMi[j].translation for j in self.joint_ids]),
                np.array([oMi[j].rotation for j in self.joint_ids]))

    def centres(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Centres of mass (..., nb, 3) from joint origins p (..., nb, 3) and orientations R."""
        return p + (R @ self.lever[:, :, None])[..., 0]


def mirrored(x: np.ndarray) -> np.ndarray:
    """Pad axis 0 with mirrored ghost samples x_{-1} = x_1, x_{N+1} = x_{N-1}."""
    return np.concatenate([x[1:2], x, x[-2:-1]])


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Vectorised log map of rotation matrices (..., 3, 3) -> rotation vectors (..., 3)."""
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(tr)
    skew = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    small = angle < 1e-6
    scale = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.sin(np.where(small, 1.0, angle))))
    return skew * scale[..., None]


def discrete_zmp(bodies: BodySet, p: np.ndarray, R: np.ndarray, h: float,
                 plane: np.ndarray | None = None) -> np.ndarray:
    """ZMP (x, y) [m] at every sample of the motion sampled as joint origins p (T, nb, 3) and
    orientations R (T, nb, 3, 3) (:meth:`BodySet.sample`), taken on the horizontal plane at
    height ``plane`` (T,) [m] (None: the ground, z = 0)."""
    c = bodies.centres(p, R)
    cp, Rp = mirrored(c), mirrored(R)
    acc = (cp[2:] - 2 * cp[1:-1] + cp[:-2]) / h**2  # (T, nb, 3)
    # Spin momentum at half steps j + 1/2, j = -1 .. N.
    dR = Rp[1:] @ np.swapaxes(Rp[:-1], -1, -2)  # R_{j+1} R_j^T
    omega = rotation_log(dR) / h  # world angular velocity
    I_world = Rp @ bodies.inertia @ np.swapaxes(Rp, -1, -2)
    I_half = 0.5 * (I_world[1:] + I_world[:-1])
    L_half = (I_half @ omega[..., None])[..., 0]
    dL = (L_half[1:] - L_half[:-1]) / h  # (T, nb, 3)
    f = bodies.mass[None, :, None] * (acc + np.array([0.0, 0.0, GRAVITY]))
    Fz = f[..., 2].sum(axis=1)
    x = (np.sum(f[..., 2] * c[..., 0] - f[..., 0] * c[..., 2], axis=1) - dL[..., 1].sum(axis=1)) / Fz
    y = (np.sum(f[..., 2] * c[..., 1] - f[..., 1] * c[..., 2], axis=1) + dL[..., 0].sum(axis=1)) / Fz
    if plane is not None:
        z0 = np.asarray(plane, dtype=float).reshape(-1)
        x = x + z0 * f[..., 0].sum(axis=1) / Fz
        y = y + z0 * f[..., 1].sum(axis=1) / Fz
    return np.column_stack([x, y])


def sample_bodies(model: pin.Model, q: np.ndarray, bodies: BodySet | None = None):
    """Forward kinematics of every row of q: (p, R) arrays for :func:`discrete_zmp`."""
    bodies = bodies or BodySet.of(model)
    data = model.createData()
    cs, Rs = [], []
    for qk in q:
        pin.forwardKinematics(model, data, qk)
        c, R = bodies.sample(data)
        cs.append(c), Rs.append(R)
    return np.array(cs), np.array(Rs)


def finite_difference_velocity(model: pin.Model, q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """q̇_k and q̈_k by central differences on the configuration manifold, ends mirrored (rest)."""
    qp = mirrored(q)
    fwd = np.array([pin.difference(model, qp[k], qp[k + 1]) for k in range(len(qp) - 1)])  # (T+1, nv)
    v = (fwd[1:] + fwd[:-1]) / (2 * h)
    a = (fwd[1:] - fwd[:-1]) / h**2
    return v, a
