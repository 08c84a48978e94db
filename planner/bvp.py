r"""Whole-horizon solution of the paper's DAE: the default method (``--method bvp``).

Forward integration of the ZMP equation diverges (its unstable mode grows like e^{ωt},
ω ≈ √(g/z_com); see ``walkgen.planner.ivp``). Imposed at every node of a time grid at once, with the
robot at rest at both ends, the same equations form a well-posed boundary-value problem.

Unknowns: the independent coordinates χ_k (base x, and y in 3D; the paper's x1) at the nodes
t_k = k h, k = 0..N. At each node the dependent coordinates follow from position analysis
(eqs. 15-16), so every driving constraint holds to round-off. The residual is the ZMP equation
at every node, written for the sampled motion (:mod:`walkgen.planner.discrete`): eq. (2) with the
inertia term, on central differences of the bodies' positions and orientations, mirrored at
the ends (rest at both ends). So the plan's samples have the desired ZMP exactly, as anyone
recomputing it from ``plan.csv`` finds.

Newton on R(χ) = [ZMP_k - ZMP_ref,k]: node k depends on χ_{k-1}, χ_k, χ_{k+1} only, so the
Jacobian is block-tridiagonal. Its columns are central differences along the position
analysis' tangent ∂q/∂χ (eq. 17), three colours at a time (column grouping: no position
analysis needed), solved by SuperLU (``scipy.sparse.linalg.splu``). A backtracking line search
rejects steps that take a leg out of reach (from the crude midpoint guess the full first step does).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from walkgen.planner.dae import DaeSystem, PositionAnalysisError
from walkgen.planner.discrete import BodySet, discrete_zmp
from walkgen.errors import ConvergenceError


@dataclass
class BvpReport:
    """What the Newton iteration did."""

    iterations: int = 0
    residual_history: list = field(default_factory=list)  #: ``max |ZMP error|`` [m] before each step
    step_history: list = field(default_factory=list)  #: accepted line-search fractions
    jacobians: int = 0  #: Newton matrices formed (the others were chord steps)
    seconds: float = 0.0

    @property
    def final_residual(self) -> float:
        return self.residual_history[-1] if self.residual_history else float("nan")


@dataclass
class Nodes:
    """The solved configurations at every node, with what the Jacobian needs."""

    chi: np.ndarray  #: (T, n_i)
    q: np.ndarray  #: (T, nq)
    tangent: np.ndarray  #: (T, nv, n_i) ∂q/∂χ
    c: np.ndarray  #: (T, nb, 3) body joint-frame origins (BodySet.sample)
    R: np.ndarray  #: (T, nb, 3, 3) body orientations


class BvpSolver:
    """Newton on the ZMP error at every node of the grid ``t``."""

    def __init__(self, dae: DaeSystem, t: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40,
                 fd_step: float = 1e-6, reuse_ratio: float = 0.05, progress: Callable[[str], None] | None = None,
                 precheck: Callable[["Nodes"], None] | None = None):
        self.dae = dae
        self.t = t
        self.h = float(t[1] - t[0])
        self.tol = tol  #: on ``max |ZMP - ZMP_ref|`` [m]
        self.max_iter = max_iter
        self.fd_step = fd_step  #: [m] along ∂q/∂χ
        self.reuse_ratio = reuse_ratio  #: keep the Newton matrix while each step cuts the error by this
        self.progress = progress or (lambda msg: None)
        self.precheck = precheck  #: called with the initial guess's nodes, before any Newton step
        self.ref, self.zmp_ref = dae.references(t)
        #: heights of the planes the ZMP is taken on (None: the ground, z = 0)
        self.zmp_plane = None if dae.gait.flat else dae.gait.zmp_plane(t).pos[:, 0]
        self.bodies = BodySet.of(dae.model)
        self.n_i = dae.n_i

    # ------------------------------------------------------------------ nodes
    def solve_nodes(self, chi: np.ndarray, q_guess: np.ndarray | None) -> Nodes:
        """Position analysis at every node; raises PositionAnalysisError at the first failure.

        ``q_guess`` (T, nq) starts each node's Newton iteration; ``None`` continues from the
        previous node instead (the first node starts at the robot's neutral posture).
        """
        dae = self.dae
        T = len(self.t)
        q = np.empty((T, dae.model.nq))
        tangent = np.empty((T, dae.model.nv, self.n_i))
        c = np.empty((T, len(self.bodies.mass), 3))
        R = np.empty((T, len(self.bodies.mass), 3, 3))
        for k in range(T):
            if q_guess is not None:
                guess = q_guess[k]
            elif k == 0:
                guess = dae.robot.q_neutral
            else:
                guess = pin.integrate(dae.model, q[k - 1], tangent[k - 1] @ (chi[k] - chi[k - 1]))
            q[k], tangent[k] = dae.position_and_tangent(chi[k], self.ref.pos[k], guess, self.t[k])
            c[k], R[k] = self.bodies.sample(dae.data)
        return Nodes(chi, q, tangent, c, R)

    def residual(self, c: np.ndarray, R: np.ndarray) -> np.ndarray:
        """ZMP error at every node (T, n_i) [m]."""
        return (discrete_zmp(self.bodies, c, R, self.h, self.zmp_plane)[:, :self.n_i]
                - self.zmp_ref.pos[:, :self.n_i])

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, nodes: Nodes) -> sp.csc_matrix:
        """Block-tridiagonal ∂R/∂χ, (T n_i) square, by coloured central differences.

        Central, not forward: the matrix is a discrete (d²/dt² - ω²) whose smallest eigenvalue
        is ~ω² h² of its largest, so the O(ε) bias of forward differences (4e-4 relative here)
        is enough to make Newton stall.
        """
        model, data, bodies = self.dae.model, self.dae.model.createData(), self.bodies
        T, ni, e = len(self.t), self.n_i, self.fd_step
        rows, cols, vals = [], [], []
        for colour in range(3):
            members = np.arange(colour, T, 3)
            for j in range(ni):
                diffs = []
                for sign in (1.0, -1.0):
                    c, R = nodes.c.copy(), nodes.R.copy()
                    for k in members:
                        qk = pin.integrate(model, nodes.q[k], sign * e * nodes.tangent[k, :, j])
                        pin.forwardKinematics(model, data, qk)
                        c[k], R[k] = bodies.sample(data)
                    diffs.append(self.residual(c, R))
                dR = (diffs[0] - diffs[1]) / (2 * e)  # (T, ni)
                for k in members:
                    for r in (k - 1, k, k + 1):
                        if 0 <= r < T:
                            rows.append(r * ni + np.arange(ni))
                            cols.append(np.full(ni, k * ni + j))
                            vals.append(dR[r])
        return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(T * ni, T * ni))

    # ------------------------------------------------------------------ Newton
    def solve(self, chi0: np.ndarray) -> tuple[Nodes, BvpReport]:
        """Newton from χ = ``chi0`` (T, n_i)."""
        start = time.perf_counter()
        report = BvpReport()
        try:
            nodes = self.solve_nodes(chi0.copy(), None)
        except PositionAnalysisError as exc:
            raise ConvergenceError(f"bvp: the initial guess is not feasible: {exc}", 0, float("nan")) from None
        if self.precheck is not None:
            self.precheck(nodes)
        R = self.residual(nodes.c, nodes.R)
        err, worst, lu = np.inf, 0, None
        for it in range(self.max_iter + 1):
            err = float(np.max(np.abs(R)))
            worst = int(np.argmax(np.max(np.abs(R), axis=1)))
            report.residual_history.append(err)
            self.progress(f"  newton {it:2d}: max |zmp - zmp_ref| = {err:.3e} m (worst at t = {self.t[worst]:.3f} s)")
            if err <= self.tol:
                report.iterations = it
                report.seconds = time.perf_counter() - start
                return nodes, report
            if it == self.max_iter:
                break
            # Chord steps: keep the factorised Newton matrix while the error keeps falling fast.
            if lu is None or err > self.reuse_ratio * report.residual_history[-2]:
                try:
                    lu = spla.splu(self.jacobian(nodes))
                except RuntimeError as exc:  # singular factor
                    raise ConvergenceError(f"bvp: singular Newton matrix at iteration {it} ({exc})", it, err) from None
                report.jacobians += 1
            delta = lu.solve(-R.ravel()).reshape(nodes.chi.shape)
            merit = float(np.sum(R**2))
            alpha, accepted, blocked = 1.0, False, None
            while alpha >= 1.0 / 1024:
                trial_chi = nodes.chi + alpha * delta
                guess = np.array([pin.integrate(self.dae.model, nodes.q[k], alpha * nodes.tangent[k] @ delta[k])
                                  for k in range(len(self.t))])
                try:
                    trial = self.solve_nodes(trial_chi, guess)
                except PositionAnalysisError as exc:
                    blocked = exc  # this step would take a leg out of reach
                    alpha *= 0.5
                    continue
                R_trial = self.residual(trial.c, trial.R)
                if float(np.sum(R_trial**2)) <= (1 - 1e-4 * alpha) * merit:
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                raise ConvergenceError(
                    f"bvp: the line search found no decrease at iteration {it}: max ZMP error {err:.3e} m "
                    f"at t = {self.t[worst]:.3f} s", it, err,
                    reach=None if blocked is None else (blocked.time, blocked.cause))
            report.step_history.append(alpha)
            nodes, R = trial, R_trial
        raise ConvergenceError(
            f"bvp: no convergence in {self.max_iter} Newton iterations: max ZMP error {err:.3e} m at "
            f"t = {self.t[worst]:.3f} s (tolerance {self.tol:.1e} m)", self.max_iter, err)
