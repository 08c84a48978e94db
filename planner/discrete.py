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
:math:`z_i - z_0`: the ZMP gains :math:`z_0 \sum f_{ix} / \sum f_{iz}` (and the same in y).
The whole-horizon solver (``walkgen.planner.bvp``)
drives exactly this quantity to the desired ZMP, so the samples it writes have that ZMP to
round-off; as h -> 0 it converges (at second order) to the centroidal ZMP of ``walkgen.planner.zmp``.
The ends are mirrored (c_{-1} = c_1), which is rest at both ends.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from walkgen.geometry import GRAVITY, jlog3, log3
from walkgen.planner.kinematics import BatchKinematics


@dataclass(frozen=True)
class BodySet:
    """The bodies that carry mass: joint ids, masses, centre-of-mass levers, inertias."""

    joint_ids: tuple
    mass: np.ndarray  #: (nb,) [kg]
    lever: np.ndarray  #: (nb, 3) centre of mass in the joint frame [m]
    inertia: np.ndarray  #: (nb, 3, 3) about the centre of mass, joint-frame axes [kg m^2]
    parents: tuple = ()  #: parent joint of every joint (the kinematic tree; index 0 the universe)
    joint_of_v: np.ndarray | None = None  #: (nv,) the joint each velocity coordinate belongs to
    #: the joints made rigid (:meth:`lumped`): they carry no body and move none, their velocity
    #: columns of the ZMP's Jacobian are zero
    rigid: frozenset = frozenset()

    @classmethod
    def of(cls, model: pin.Model) -> BodySet:
        ids = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
        joint_of_v = np.zeros(model.nv, dtype=int)
        for j in range(1, model.njoints):
            joint_of_v[model.joints[j].idx_v:model.joints[j].idx_v + model.joints[j].nv] = j
        return cls(tuple(int(j) for j in ids), np.array([model.inertias[j].mass for j in ids]),
                   np.array([model.inertias[j].lever for j in ids]),
                   np.array([model.inertias[j].inertia for j in ids]),
                   tuple(int(p) for p in model.parents), joint_of_v)

    @classmethod
    def lumped(cls, model: pin.Model, held: Sequence[int], q_ref: np.ndarray) -> BodySet:
        r"""The bodies of ``model`` with the subtree of every joint in ``held`` (joint ids, each
        with its whole subtree held) rigid at ``q_ref`` and carried by its first joint not held:
        each such joint's own body and the held subtrees it carries become four equivalent bodies.

        The sampled ZMP (:func:`zmp_terms`) and its derivatives are sums over bodies of terms
        that, for bodies rigidly attached to one joint frame (c_i = p + R l_i, R_i = R R_i0), are
        linear in m_i, m_i l_i, m_i l_i l_iᵀ and R_i0 I_i R_i0ᵀ: the central differences are
        linear in c_i, f_i c_iᵀ is quadratic in l_i, and every member turns with the carrier
        (one ω). Any bodies with the same mass m, first moment m l̄, second moment S about the
        joint and summed spin inertia give the same ZMP, exactly (round-off). Four equal masses
        m/4 at l̄ + √(3/m) S_c^{1/2} v_j, v_j the unit vertices of a regular tetrahedron
        (Σ v_j = 0, Σ v_j v_jᵀ = 4/3 I), S_c = S - m l̄ l̄ᵀ, each with a quarter of the spin
        inertia, have them. Talos (20 joints held: torso, arms, head): 33 bodies -> 16."""
        rigid = cls.rigid_joints(model, held)
        data = model.createData()
        pin.forwardKinematics(model, data, q_ref)
        carrier = {0: 0}  # joint -> the joint that carries its body
        for j in range(1, model.njoints):
            carrier[j] = carrier[model.parents[j]] if j in rigid else j
        groups: dict = {}
        for j in range(1, model.njoints):
            if model.inertias[j].mass > 0:
                groups.setdefault(carrier[j], []).append(j)
        tetra = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(3.0)
        ids, mass, lever, inertia = [], [], [], []
        for a in sorted(groups):
            members = groups[a]
            if members == [a]:
                ids.append(a)
                mass.append(model.inertias[a].mass)
                lever.append(np.array(model.inertias[a].lever))
                inertia.append(np.array(model.inertias[a].inertia))
                continue
            m, first, S, spin = 0.0, np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3))
            for i in members:
                aMi = data.oMi[a].actInv(data.oMi[i])
                Ii = model.inertias[i]
                c = aMi.act(np.array(Ii.lever))
                m += Ii.mass
                first += Ii.mass * c
                S += Ii.mass * np.outer(c, c)
                spin += aMi.rotation @ np.array(Ii.inertia) @ aMi.rotation.T
            bar = first / m
            w, V = np.linalg.eigh(S - m * np.outer(bar, bar))
            root = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T  # S_c^{1/2}
            for v in tetra:
                ids.append(a)
                mass.append(m / 4)
                lever.append(bar + np.sqrt(3.0 / m) * root @ v)
                inertia.append(spin / 4)
        base = cls.of(model)
        return cls(tuple(ids), np.array(mass), np.array(lever), np.array(inertia), base.parents, base.joint_of_v,
                   rigid)

    @staticmethod
    def rigid_joints(model: pin.Model, held: Sequence[int]) -> frozenset:
        """The joints of ``held`` whose whole subtree is held and whose chain to the root reaches a
        joint not held (not the universe): those :meth:`lumped` makes rigid."""
        held = {int(j) for j in held}
        parents = [int(p) for p in model.parents]
        free_below = set()  # joints with a joint not held in their subtree (itself included)
        for j in range(model.njoints - 1, 0, -1):  # children have larger indices than their parents
            if j not in held or j in free_below:
                free_below.add(j)
                free_below.add(parents[j])
        out = set()
        for j in range(1, model.njoints):
            if j in held and j not in free_below and (parents[j] in out or parents[j] not in held) and parents[j] != 0:
                out.add(j)
        return frozenset(out)

    @cached_property
    def subtree_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """(the velocity columns not :attr:`rigid` (nc,); (nb, nc) 1.0 where the column's joint is
        the body's joint or one of its ancestors: the column moves the body)."""
        cols = self.moving_columns
        out = np.zeros((len(self.joint_ids), cols.size))
        for b, j in enumerate(self.joint_ids):
            chain = set()
            while j > 0:
                chain.add(j)
                j = self.parents[j]
            out[b] = np.isin(self.joint_of_v[cols], list(chain))
        return cols, out

    @property
    def moving_columns(self) -> np.ndarray:
        """The velocity columns whose joint is not :attr:`rigid` (all of them for :meth:`of`)."""
        return np.flatnonzero(~np.isin(self.joint_of_v, list(self.rigid)))

    def centres(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Centres of mass (..., nb, 3) from joint origins p (..., nb, 3) and orientations R."""
        return p + (R @ self.lever[:, :, None])[..., 0]


def mirrored(x: np.ndarray) -> np.ndarray:
    """Pad axis 0 with mirrored ghost samples x_{-1} = x_1, x_{N+1} = x_{N-1}."""
    return np.concatenate([x[1:2], x, x[-2:-1]])


def discrete_zmp(bodies: BodySet, p: np.ndarray, R: np.ndarray, h: float,
                 plane: np.ndarray | None = None) -> np.ndarray:
    """ZMP (x, y) [m] at every sample of the motion sampled as joint origins p (T, nb, 3) and
    orientations R (T, nb, 3, 3) (:func:`sample_bodies`), on the ground (z = 0) or, if ``plane``
    (T,) is given, on the horizontal plane z = plane[k] at sample k (x += z0 Σf_x / Σf_z, and y)."""
    return zmp_terms(bodies, bodies.centres(p, R), R, h, plane)[0]


def zmp_terms(bodies: BodySet, c: np.ndarray, R: np.ndarray, h: float, plane: np.ndarray | None = None):
    """The ZMP (T, 2) and the intermediate terms its derivative needs, from centres of mass c
    (T, nb, 3) and orientations R (T, nb, 3, 3)."""
    cp, Rp = mirrored(c), mirrored(R)
    acc = (cp[2:] - 2 * cp[1:-1] + cp[:-2]) / h**2  # (T, nb, 3)
    # Spin momentum at half steps j + 1/2, j = -1 .. N.
    # Transposes copied once: matmul on a transposed view takes numpy's slow strided loop (same
    # numbers either way; this is ~40% faster on Talos).
    Rt = np.ascontiguousarray(np.swapaxes(Rp, -1, -2))
    dR = Rp[1:] @ Rt[:-1]  # R_{j+1} R_j^T
    phi = log3(dR)
    omega = phi / h  # world angular velocity
    I_world = (Rp @ bodies.inertia) @ Rt
    I_half = 0.5 * (I_world[1:] + I_world[:-1])
    L_half = (I_half @ omega[..., None])[..., 0]
    dL = (L_half[1:] - L_half[:-1]) / h  # (T, nb, 3)
    f = bodies.mass[None, :, None] * (acc + np.array([0.0, 0.0, GRAVITY]))
    Fz = f[..., 2].sum(axis=1)
    z_rel = c[..., 2] if plane is None else c[..., 2] - np.asarray(plane, dtype=float)[:, None]
    x = (np.sum(f[..., 2] * c[..., 0] - f[..., 0] * z_rel, axis=1) - dL[..., 1].sum(axis=1)) / Fz
    y = (np.sum(f[..., 2] * c[..., 1] - f[..., 1] * z_rel, axis=1) + dL[..., 0].sum(axis=1)) / Fz
    return np.column_stack([x, y]), (f, Fz, z_rel, dR, phi, omega, I_world, I_half)


def discrete_zmp_derivatives(bodies: BodySet, c: np.ndarray, R: np.ndarray, h: float,
                             plane: np.ndarray | None = None):
    r"""The ZMP of :func:`discrete_zmp` and its derivatives with respect to every body's samples.

    Takes centres of mass c (T, nb, 3) (:meth:`BodySet.centres`) and orientations R. Returns
    ``(zmp, Gc, Gr)``: zmp (T, 2); ``Gc[k, s, r, i]`` (3,) is ∂zmp_{k,r}/∂c_{i,k+s-1} and
    ``Gr[k, s, r, i]`` (3,) the derivative with respect to a world-frame rotation δ of body i at
    sample k+s-1 (R -> exp([δ]) R), s = 0, 1, 2; both (T, 3, 2, nb, 3). The mirrored ends are
    folded in: a ghost sample's entries are added to the sample it mirrors, so the entries for
    samples -1 and T are zero.

    With :math:`f_i = m_i (\ddot c_i + g e_z)`, :math:`N_x = \sum f_{iz} c_{ix} - f_{ix} (c_{iz} - z_0)
    - \sum \dot L_{iy}` and :math:`x = N_x / F_z`, the centre terms are
    :math:`\partial x/\partial c_{i,k+s-1} = [m_i w_s (-(c_{iz}-z_0), 0, c_{ix} - x)
    + [s = 1] (f_{iz}, 0, -f_{ix})] / F_z` with w = (1, -2, 1)/h². The spin terms differentiate
    :math:`L_{j+1/2} = \bar I_{j+1/2} \log(R_{j+1} R_j^T)/h`:
    the log through its right Jacobian inverse (``pin.Jlog3``), the world inertia
    :math:`R I R^T` through :math:`\partial (R I R^T ω)/\partial δ = I_w [ω]_\times - [I_w ω]_\times`.
    """
    zmp, terms = zmp_terms(bodies, c, R, h, plane)
    return (zmp, *_derivative_chunk(bodies, c, zmp, terms, h, 0, c.shape[0]))


def _derivative_chunk(bodies: BodySet, c, zmp, terms, h: float, lo: int, hi: int, rows: int = 2):
    """Gc, Gr of :func:`discrete_zmp_derivatives` for the nodes lo..hi-1, from the ZMP's terms;
    ``rows`` = 1: the x row only (a planar robot's, whose y row the solver does not use)."""
    f, Fz, z_rel, A, phi, omega, Iw, Ih = terms
    T, nb = c.shape[:2]
    n = hi - lo
    cc, zz, zr, ff, Fzc = c[lo:hi], zmp[lo:hi], z_rel[lo:hi], f[lo:hi], Fz[lo:hi]
    m = bodies.mass[None, :]
    w = np.array([1.0, -2.0, 1.0]) / h**2
    Gc = np.zeros((n, 3, rows, nb, 3))
    inv = (1.0 / Fzc)[:, None]
    for s in range(3):
        mw = m * w[s] * inv  # (n, nb)
        Gc[:, s, 0, :, 0] = -mw * zr
        Gc[:, s, 0, :, 2] = mw * (cc[..., 0] - zz[:, 0:1])
        if rows == 2:
            Gc[:, s, 1, :, 1] = -mw * zr
            Gc[:, s, 1, :, 2] = mw * (cc[..., 1] - zz[:, 1:2])
    Gc[:, 1, 0, :, 0] += ff[..., 2] * inv
    Gc[:, 1, 0, :, 2] -= ff[..., 0] * inv
    if rows == 2:
        Gc[:, 1, 1, :, 1] += ff[..., 2] * inv
        Gc[:, 1, 1, :, 2] -= ff[..., 1] * inv
    # Spin momentum L_j (half step between padded samples j and j+1): D0 = ∂L_j/∂δ_j, D1 = ∂L_j/∂δ_{j+1},
    # rows x and y only (the ZMP uses dL_x and dL_y); node k uses the half steps j = k, k+1.
    j = slice(lo, hi + 1)
    om, Iw0, Iw1 = omega[j], Iw[lo:hi + 1], Iw[lo + 1:hi + 2]
    IhJ = Ih[j][..., :2, :] @ jlog3(phi[j]) / h
    D0 = 0.5 * _inertia_turn_rows(Iw0, om) - IhJ
    # (the transposes copied: matmul on a transposed view takes numpy's slow strided loop, 7× slower here)
    D1 = 0.5 * _inertia_turn_rows(Iw1, om) + IhJ @ np.ascontiguousarray(np.swapaxes(A[j], -1, -2))
    # ∂dL_k/∂δ_{k+s-1}, dL_k = (L_{k+1} - L_k)/h: -D0_k, D0_{k+1} - D1_k, D1_{k+1}; x = ... - dL_y, y = ... + dL_x.
    scale = (1.0 / (h * Fzc))[:, None, None]
    Gr = np.empty((n, 3, rows, nb, 3))
    for s, D in enumerate((-D0[:-1], D0[1:] - D1[:-1], D1[1:])):
        Gr[:, s, 0] = -D[:, :, 1] * scale
        if rows == 2:
            Gr[:, s, 1] = D[:, :, 0] * scale
    for G in (Gc, Gr):  # fold the ghosts: sample -1 is sample 1, sample T is sample T-2
        if lo == 0:
            G[0, 2] += G[0, 0]
            G[0, 0] = 0.0
        if hi == T:
            G[-1, 0] += G[-1, 2]
            G[-1, 2] = 0.0
    return Gc, Gr


def _inertia_turn_rows(Iw: np.ndarray, om: np.ndarray) -> np.ndarray:
    """Rows x, y of I_w [ω]x - [I_w ω]x (..., 2, 3) for inertias I_w (..., 3, 3) and ω (..., 3):
    row r of I_w [ω]x is (row r of I_w) × ω. Component by component (~2x faster than the 3x3
    products on these stacks)."""
    wx, wy, wz = om[..., 0], om[..., 1], om[..., 2]
    u = Iw[..., 0] * wx[..., None] + Iw[..., 1] * wy[..., None] + Iw[..., 2] * wz[..., None]  # I_w ω
    a, b = Iw[..., 0, :], Iw[..., 1, :]
    out = np.empty(Iw.shape[:-2] + (2, 3))
    out[..., 0, 0] = a[..., 1] * wz - a[..., 2] * wy
    out[..., 0, 1] = a[..., 2] * wx - a[..., 0] * wz + u[..., 2]
    out[..., 0, 2] = a[..., 0] * wy - a[..., 1] * wx - u[..., 1]
    out[..., 1, 0] = b[..., 1] * wz - b[..., 2] * wy - u[..., 2]
    out[..., 1, 1] = b[..., 2] * wx - b[..., 0] * wz
    out[..., 1, 2] = b[..., 0] * wy - b[..., 1] * wx + u[..., 0]
    return out


def zmp_and_configuration_jacobian(bodies: BodySet, c: np.ndarray, R: np.ndarray, J: np.ndarray, h: float,
                                   plane: np.ndarray | None = None, chunk: int = 128):
    """The ZMP (T, 2) and ∂zmp_k/∂q_{k+s-1} (T, 3, 2, nv): :func:`discrete_zmp_derivatives` then
    :func:`zmp_configuration_jacobian`, a chunk of nodes at a time (temporaries that stay in cache)."""
    zmp, terms = zmp_terms(bodies, c, R, h, plane)
    return zmp, zmp_configuration_jacobian_of_terms(bodies, c, zmp, terms, J, h, chunk)


def zmp_configuration_jacobian_of_terms(bodies: BodySet, c: np.ndarray, zmp: np.ndarray, terms: tuple,
                                        J: np.ndarray, h: float, chunk: int = 128, rows: int = 2) -> np.ndarray:
    """∂zmp_k/∂q_{k+s-1} (T, 3, rows, nv) from the ZMP and its terms (:func:`zmp_terms`) at centres c:
    x and y (``rows`` = 2) or x only (1)."""
    T = c.shape[0]
    out = np.empty((T, 3, rows, J.shape[2]))
    for lo in range(0, T, chunk):
        hi = min(T, lo + chunk)
        Gc, Gr = _derivative_chunk(bodies, c, zmp, terms, h, lo, hi, rows)
        out[lo:hi] = _configuration_chunk(bodies, Gc, Gr, c, J, np.arange(lo, hi))
    return out


def zmp_configuration_jacobian(bodies: BodySet, Gc: np.ndarray, Gr: np.ndarray, c: np.ndarray,
                               J: np.ndarray, chunk: int = 128) -> np.ndarray:
    """∂zmp_k/∂q_{k+s-1} (T, 3, 2, nv), s = 0, 1, 2, in the tangent space of each sample's
    configuration (``pin.integrate``), from :func:`discrete_zmp_derivatives`' Gc, Gr, the centres c
    (T, nb, 3) and each sample's joint Jacobians J (T, 6, nv): ``data.J`` after
    ``pin.computeJointJacobians``, world axes, about the world origin.

    A body's centre moves by (J_lin - [c]x J_ang) q̇ and turns by J_ang q̇ over the columns of its
    supporting joints, so a row gradient (g_c, g_δ) on body i becomes the 6-vector
    (g_c, g_δ + c × g_c) applied to J's columns. Column v moves every body in the subtree of its
    joint: the 6-vectors are summed over subtrees (a product with a 0/1 matrix) before touching J.
    """
    T = c.shape[0]
    out = np.empty((T, 3, Gc.shape[2], J.shape[2]))
    for lo in range(0, T, chunk):  # chunks of nodes: temporaries that stay in cache
        hi = min(T, lo + chunk)
        out[lo:hi] = _configuration_chunk(bodies, Gc[lo:hi], Gr[lo:hi], c, J, np.arange(lo, hi))
    return out


def _configuration_chunk(bodies: BodySet, Gc, Gr, c, J, nodes) -> np.ndarray:
    T = c.shape[0]
    idx = np.clip(nodes[:, None] + np.arange(-1, 2)[None, :], 0, T - 1)  # folded entries are 0
    cs = c[idx][:, :, None]  # (n, 3, 1, nb, 3)
    cx, cy, cz = cs[..., 0], cs[..., 1], cs[..., 2]
    gx, gy, gz = Gc[..., 0], Gc[..., 1], Gc[..., 2]
    # Column v moves every body in its joint's subtree: the bodies' 6-vectors summed over each
    # column's subtree by one product with the 0/1 matrix ``subtree`` (nb, nc), component by component
    cols, subtree = bodies.subtree_columns
    Jn = J[idx][..., cols][:, :, None]  # (n, 3, 1, 6, nc)
    part = None
    for e, value in enumerate((gx, gy, gz, Gr[..., 0] + cy * gz - cz * gy, Gr[..., 1] + cz * gx - cx * gz,
                               Gr[..., 2] + cx * gy - cy * gx)):
        # out[k, s, r, v] = Σ_e W_e[k, s, r, v] J[k+s-1][e, v], W_e the subtree sums of component e
        term = (value @ subtree) * Jn[..., e, :]
        part = term if part is None else part + term
    if cols.size == J.shape[2]:
        return part
    out = np.zeros(part.shape[:-1] + (J.shape[2],))
    out[..., cols] = part
    return out


def sample_bodies(model: pin.Model, q: np.ndarray, bodies: BodySet | None = None):
    """Forward kinematics of every row of q: (p, R) arrays for :func:`discrete_zmp`."""
    bodies = bodies or BodySet.of(model)
    H, _ = BatchKinematics(model)(np.atleast_2d(q), jacobians=False)
    Hb = H[:, list(bodies.joint_ids)]
    return Hb[..., :3, 3], Hb[..., :3, :3]


def finite_difference_velocity(model: pin.Model, q: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """q̇_k and q̈_k by central differences on the configuration manifold, ends mirrored (rest)."""
    qp = mirrored(q)
    fwd = np.array([pin.difference(model, qp[k], qp[k + 1]) for k in range(len(qp) - 1)])  # (T+1, nv)
    v = (fwd[1:] + fwd[:-1]) / (2 * h)
    a = (fwd[1:] - fwd[:-1]) / h**2
    return v, a
