r"""The paper's DAE on Pinocchio: position, velocity and acceleration analysis (Section 3)
and the standing start (Section 4), for any :class:`~walkgen.models.robot.Robot`.

Generalized-coordinate partitioning: the independent coordinates χ (the base's world x, and y
for a 3D robot; the paper's x1) are given, the rest of q follows from the driving
constraints. In joint coordinates the paper's square matrix of eqs. (15) and (17) is

.. math::

    M(q) = \begin{bmatrix} Φ_q \\ S \end{bmatrix}, \qquad S = \partial χ / \partial q,

so position analysis iterates :math:`M Δq = -[Φ; χ(q) - χ]` (eqs. 15-16), velocity analysis
solves :math:`M \dot q = [-Φ_t; \dot χ]` (eq. 17), and the accelerations are
:math:`\ddot q = Q_χ \ddot χ + \ddot q_γ` with :math:`M Q_χ = [0; I]` and
:math:`M \ddot q_γ = [γ; -σ]`. Substituted into the ZMP row(s) :math:`ρ = A \ddot q + b`
(eq. 18's first row, :mod:`walkgen.planner.zmp`) this gives the node equation

.. math::

    ρ(χ, \dot χ, \ddot χ, t) = (A Q_χ) \ddot χ + A \ddot q_γ + b = 0,

linear in χ̈. Forward integration (``walkgen.planner.ivp``) solves it for χ̈; the whole-horizon
solver (``walkgen.planner.bvp``) imposes it at every node of a time grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin
import scipy.linalg
from scipy.linalg.lapack import dgesv

from walkgen.errors import WalkgenError
from walkgen.geometry import rotation_y, rotation_z
from walkgen.models.robot import Robot
from walkgen.planner.constraints import DrivingConstraints
from walkgen.planner.gait import GaitReference
from walkgen.planner.zmp import CentroidalZmp, total_mass


class PositionAnalysisError(WalkgenError):
    """Newton position analysis (eqs. 15-16) failed: typically a leg out of reach."""

    exit_code = 1

    def __init__(self, message: str, cause: str, time: float = float("nan")):
        super().__init__(message)
        self.cause = cause
        self.time = time  #: [s] the node that failed


@dataclass(frozen=True)
class NodeState:
    """Everything known at one node after position, velocity and acceleration analysis."""

    q: np.ndarray  #: configuration
    v: np.ndarray  #: q̇
    Q_chi: np.ndarray  #: ∂q̈/∂χ̈ (nv x n_i)
    qdd_gamma: np.ndarray  #: q̈ at χ̈ = 0
    rho_A: np.ndarray  #: ∂ρ/∂χ̈ = A Q_χ (n_i x n_i) [m s^2 / m]
    rho_0: np.ndarray  #: ρ at χ̈ = 0 [m]

    def chi_dd(self) -> np.ndarray:
        """χ̈ that satisfies the ZMP equation: the DAE's right-hand side (eq. 18)."""
        return np.linalg.solve(self.rho_A, -self.rho_0)


class DaeSystem:
    """The ZMP equation plus driving constraints of one robot on one gait."""

    def __init__(self, robot: Robot, gait: GaitReference, *, tol: float = 1e-12, max_iter: int = 30,
                 posture_joints: tuple = ()):
        self.robot = robot
        self.gait = gait
        self.model = robot.model
        self.constraints = DrivingConstraints(robot, gait, posture_joints)
        self.data = self.constraints.data  # one Data: the last kinematics computed is the one read
        self.n_i = self.constraints.n_independent
        self.tol = tol  #: position analysis tolerance on ``max |Φ|`` [m, rad]
        self.max_iter = max_iter
        self.mass = total_mass(self.model)
        if self.constraints.m + self.n_i != self.model.nv:
            raise ValueError(f"{robot.name}: {self.constraints.m} constraints + {self.n_i} independent "
                             f"coordinates do not match nv = {self.model.nv}")
        self._reach_setup()

    @cached_property
    def centroidal(self) -> CentroidalZmp:
        """The ZMP rows and multibody ZMP by centroidal dynamics, made when first asked for (its two
        Pinocchio Data cost 2.5 ms on Talos, at every walk a replan tries, which does not use them)."""
        return CentroidalZmp(self.model)

    # ------------------------------------------------------------------ references
    def references(self, t):
        """(constraint references, ZMP reference) at times ``t``."""
        return self.constraints.references(t), self.gait.zmp(t)

    # ------------------------------------------------------------------ eqs. (15)-(16)
    def position_analysis(self, chi: np.ndarray, ref_pos: np.ndarray, q_guess: np.ndarray,
                          t: float = float("nan")) -> np.ndarray:
        """Solve Φ(q, t) = 0 with χ(q) = χ by Newton (eqs. 15-16), starting at ``q_guess``.

        On return ``self.data.oMi`` holds the joint placements of the solution (frames and
        Jacobians may be those of the last Newton iterate, within ~1e-10 of it).
        """
        c, model = self.constraints, self.model
        q = q_guess.copy()
        err = np.inf
        m = c.m
        F = np.empty(model.nv)
        M = np.empty((model.nv, model.nv))
        for _ in range(self.max_iter):
            c.at(q)
            F[:m] = c.residual(q, ref_pos)
            F[m:] = c.independent() - chi
            err = np.max(np.abs(F))
            if err <= self.tol:
                return q
            M[:m] = c.jacobian()
            M[m:] = c.independent_jacobian()
            _, _, dq, info = dgesv(M, -F)  # LAPACK directly: numpy.linalg's checks cost more than a 9x9 solve
            if info != 0:
                break
            step = np.max(np.abs(dq))
            if not np.isfinite(step) or step > 10.0:
                break
            q = pin.integrate(model, q, dq)
            if step < 1e-10:  # Newton converges quadratically: the residual is now ~ step^2
                pin.forwardKinematics(model, self.data, q)
                return q
        cause = self.reach_diagnosis(chi, ref_pos, t)
        raise PositionAnalysisError(
            f"position analysis failed at t = {t:.3f} s (max |Φ| = {err:.2e} after {self.max_iter} "
            f"iterations): {cause}", cause, t)

    def partition_matrix(self) -> np.ndarray:
        """M = [Φ_q; S] of eqs. (15) and (17), after ``constraints.at(q)``."""
        return np.vstack([self.constraints.jacobian(), self.constraints.independent_jacobian()])

    def tangent(self, M: np.ndarray | None = None) -> np.ndarray:
        """∂q/∂χ at fixed t (nv x n_i): eq. (17) with χ̇ = I and Φ_t = 0.

        ``M`` = [Φ_q; S]; by default formed at the last ``constraints.at(q)``.
        """
        rhs = np.zeros((self.model.nv, self.n_i))
        rhs[self.constraints.m:] = np.eye(self.n_i)
        _, _, x, info = dgesv(self.partition_matrix() if M is None else M, rhs)
        if info != 0:
            raise PositionAnalysisError("singular partition matrix [Φ_q; S]: the legs are straight", "singular")
        return x

    # ------------------------------------------------------------------ eqs. (17)-(18)
    def analyse(self, q: np.ndarray, chi_d: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray,
                zmp_ref: np.ndarray, zmp_z: float = 0.0) -> NodeState:
        """Velocity analysis (eq. 17) and the acceleration terms of eq. (18) at a solved q
        (ZMP on the plane at height ``zmp_z`` [m])."""
        c = self.constraints
        c.at(q)
        M = self.partition_matrix()
        m = c.m
        rhs_v = np.concatenate([ref_vel, chi_d])
        lu = _lu(M)
        v = lu(rhs_v)
        c.at(q, v)
        gamma = c.gamma(ref_acc)
        sigma = c.independent_bias()
        rhs = np.zeros((self.model.nv, self.n_i + 1))
        rhs[m:, :self.n_i] = np.eye(self.n_i)
        rhs[:m, -1] = gamma
        rhs[m:, -1] = -sigma
        sol = lu(rhs)
        Q_chi, qdd_gamma = sol[:, :self.n_i], sol[:, -1]
        rows = self.centroidal.rows(q, v, zmp_ref, self.n_i, zmp_z)
        return NodeState(q, v, Q_chi, qdd_gamma, rows.A @ Q_chi, rows.A @ qdd_gamma + rows.b)

    def multibody_zmp(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, plane_z: float = 0.0) -> np.ndarray:
        return self.centroidal.zmp(q, v, a, plane_z)

    def constraint_residual(self, q: np.ndarray, ref_pos: np.ndarray) -> float:
        """``max |Φ(q, t)|`` [m, rad]."""
        self.constraints.at(q)
        return float(np.max(np.abs(self.constraints.residual(q, ref_pos))))

    # ------------------------------------------------------------------ Section 4
    def standing_state(self, t: float = 0.0, q_guess: np.ndarray | None = None) -> np.ndarray:
        r"""Standing configuration with zero velocity and acceleration (Section 4, eqs. 19-23).

        With q̇ = q̈ = 0 the ZMP equation (2) reduces to f_ZMP = c_x - x_ZMP = 0 (eq. 19, divided
        by -M g): the centre of mass over the desired ZMP. Newton-Raphson on
        R = [f_ZMP; Φ] = 0 (eqs. 20-21) with R_q = [J_com; Φ_q] (eqs. 22-23).
        """
        c, model, data = self.constraints, self.model, self.data
        ref, zmp = self.references(t)
        q = (self.robot.q_neutral if q_guess is None else q_guess).copy()
        axes = list(c.independent_axes)
        err = np.inf
        for _ in range(self.max_iter):
            c.at(q)
            com = pin.centerOfMass(model, data, q)
            F = np.concatenate([com[axes] - zmp.pos[0, :self.n_i], c.residual(q, ref.pos[0])])
            err = np.max(np.abs(F))
            if err <= self.tol:
                return q
            Jc = pin.jacobianCenterOfMass(model, data, q)[axes]
            try:
                dq = np.linalg.solve(np.vstack([Jc, c.jacobian()]), -F)
            except np.linalg.LinAlgError:  # a leg at a singularity (straight): no step changes its length
                raise PositionAnalysisError(
                    f"standing state not found at t = {t} s: the legs' constraint Jacobian is singular at the "
                    f"posture (a straight knee? bend the robot's standing knees)", "standing") from None
            q = pin.integrate(model, q, dq)
        raise PositionAnalysisError(f"standing state not found at t = {t} s (residual {err:.2e})", "standing")

    # ------------------------------------------------------------------ reach
    def _reach_setup(self) -> None:
        """Fixed offsets base -> hip and sole -> ankle, read off the model at its neutral posture."""
        model, data, r = self.model, self.data, self.robot
        pin.framesForwardKinematics(model, data, r.q_neutral)
        oMb = data.oMf[r.frame_id(r.base_frame)]
        self._hip_offset, self._ankle_offset = {}, {}
        for side in r.sole_frames:
            self._hip_offset[side] = (oMb.inverse() * data.oMf[r.frame_id(r.hip_frames[side])]).translation
            oMs = data.oMf[r.frame_id(r.sole_frames[side])]
            self._ankle_offset[side] = (oMs.inverse() * data.oMf[r.frame_id(r.ankle_frames[side])]).translation

    def hip_ankle_targets(self, t: np.ndarray):
        """Hip positions relative to the base's (x, y) and ankle target positions, per side, (T, 3).

        The last grid's answer is kept: the reach and pendulum checks and the solver ask for the
        same ``t`` (the same array object). Callers do not change the arrays returned."""
        cached = getattr(self, "_hip_ankle_cache", None)
        if cached is not None and cached[0] is t:
            return cached[1]
        out = self._hip_ankle_targets(t)
        self._hip_ankle_cache = (t, out)
        return out

    def _hip_ankle_targets(self, t: np.ndarray):
        with self.gait.kept_feet():  # the soles' poses once for the base yaw, the soles and their yaws
            return self._hip_ankle_targets_kept(np.atleast_1d(t))

    def _hip_ankle_targets_kept(self, t: np.ndarray):
        """(hips, ankles) of :meth:`hip_ankle_targets` at ``t`` (inside ``kept_feet``)."""
        g, w = self.gait, self.gait.walk
        Rb = rotation_y(w.base_pitch)
        Rf = rotation_y(w.foot_pitch)
        z = g.base_height(t).pos[:, 0]
        planar = self.robot.planar
        base_yaw = None if planar else g.base_yaw(t).pos[:, 0]
        hips, ankles = {}, {}
        for side in self.robot.sole_frames:
            hip = np.zeros((t.size, 3))
            hip[:, 2] = z
            if planar:
                hips[side] = hip + Rb @ self._hip_offset[side]
                ankles[side] = g.sole(side, t).pos + Rf @ self._ankle_offset[side]
            else:
                hips[side] = hip + rotation_z(base_yaw) @ (Rb @ self._hip_offset[side])
                sole_yaw = g.sole_yaw(side, t).pos[:, 0]
                ankles[side] = g.sole(side, t).pos + rotation_z(sole_yaw) @ (Rf @ self._ankle_offset[side])
        return hips, ankles

    def reach_diagnosis(self, chi: np.ndarray, ref_pos: np.ndarray, t: float) -> str:
        """Name the leg that cannot reach when the base is at χ at time t."""
        if not np.isfinite(t):
            return "no converged configuration"
        hips, ankles = self.hip_ankle_targets(np.array([t]))
        worst, text = -np.inf, "no leg out of reach; the constraint Jacobian is singular"
        for side in hips:
            hip = hips[side][0].copy()
            hip[:self.n_i] += chi
            dist = np.linalg.norm(hip - ankles[side][0])
            excess = dist - self.robot.leg_reach
            if excess > worst and excess > -0.01 * self.robot.leg_reach:
                worst = excess
                text = (f"the {side} leg is out of reach: hip-ankle distance {dist:.3f} m, "
                        f"legs reach {self.robot.leg_reach:.3f} m (base x = {chi[0]:.3f} m)")
        return text


def _lu(M: np.ndarray):
    factor = scipy.linalg.lu_factor(M, check_finite=False)
    return lambda b: scipy.linalg.lu_solve(factor, b, check_finite=False)


__all__ = ["DaeSystem", "NodeState", "PositionAnalysisError"]
