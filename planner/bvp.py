r"""Whole-horizon solution of the paper's DAE: the default method (``--method bvp``).

Forward integration of the ZMP equation diverges (its unstable mode grows like e^{ωt},
ω ≈ √(g/z_com); see ``walkgen.planner.ivp``). Imposed at every node of a time grid at once, with the
robot at rest at both ends, the same equations form a well-posed boundary-value problem.

**Full-space Newton.** The unknowns are the configurations q_k at all nodes t_k = k h, k = 0..N.
The residuals at node k are the driving constraints Φ(q_k, t_k) (m rows) and the ZMP equation
of the sampled motion (:mod:`walkgen.planner.discrete`; n_i rows: x, and y in 3D): eq. (2) with
the inertia term, on central differences of the bodies' positions and orientations, mirrored at
the ends (rest at both ends). m + n_i = nv, so the system is square. The plan's samples then
have the desired ZMP exactly, as anyone recomputing it from ``plan.csv`` finds.

The Jacobian is analytic: Φ_q from the frame Jacobians (:class:`DrivingConstraints`), and the ZMP
rows' derivatives with respect to q_{k-1}, q_k, q_{k+1} from each body's centre and orientation
(:func:`~walkgen.planner.discrete.discrete_zmp_derivatives`) times Pinocchio's joint Jacobians.
One kinematics sweep over all nodes per iteration, vectorised over the nodes
(:mod:`walkgen.planner.kinematics`); no position analysis inside the loop.

The Newton system is banded: Φ rows are block-diagonal, ZMP rows couple neighbours. It is
solved by eliminating the constraint rows node by node, exactly (a Schur complement, not an
approximation): with M_k = [Φ_q; S] (S = ∂χ/∂q, χ the base's x and y, the paper's x1),
Δq_k = a_k + N_k Δχ_k where M_k a_k = [-Φ_k; 0] and M_k N_k = [0; I] (all nodes at once, block by
block: :class:`BlockSolver`), and the ZMP rows become a block-tridiagonal (N+1) n_i system in
Δχ, factored by SuperLU.
The matrix is formed at every iteration (Newton's quadratic convergence beats chord steps with a
kept factorisation). Only the step predicted to be the last one may keep the previous point's ZMP
Jacobian G (most of a sweep's time), when the error history predicts it converges all the same.
A backtracking line search on Σ Φ² + Σ (ZMP error)² guards each step. The measurements behind
these choices: ``docs/notes/planner.md``.

The starting configurations come from the paper's position analysis (eqs. 15-16) at the
initial guess of χ: node after node at every 64th node, then by batched Newton from cubic splines,
at every 4th node, then at all nodes at once; to a loose tolerance, as the full-space Newton
finishes the constraints too.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import CubicSpline
from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

from walkgen.errors import ConvergenceError
from walkgen.planner.dae import DaeSystem, PositionAnalysisError
from walkgen.planner.discrete import BodySet, zmp_configuration_jacobian_of_terms, zmp_terms
from walkgen.planner.kinematics import BatchKinematics


@dataclass
class BvpReport:
    """What the Newton iteration did."""

    iterations: int = 0
    residual_history: list = field(default_factory=list)  #: ``max |ZMP error|`` [m] before each step
    constraint_history: list = field(default_factory=list)  #: ``max |Φ|`` [m, rad] before each step
    step_history: list = field(default_factory=list)  #: accepted line-search fractions
    jacobians: int = 0  #: Newton matrices formed
    zmp_jacobians: int = 0  #: ZMP Jacobians G computed (the last step may reuse the previous one)
    sweeps: int = 0  #: Pinocchio sweeps over all nodes (one per iteration, more if the line search cuts)
    seconds: float = 0.0

    @property
    def final_residual(self) -> float:
        return self.residual_history[-1] if self.residual_history else float("nan")


@dataclass
class Nodes:
    """The configurations at every node, their residuals, and (after a Jacobian sweep) their
    Jacobians."""

    q: np.ndarray  #: (T, nq)
    chi: np.ndarray  #: (T, n_i) independent coordinates χ(q)
    phi: np.ndarray  #: (T, m) Φ(q_k, t_k)
    zmp_error: np.ndarray  #: (T, n_i) [m]
    c: np.ndarray  #: (T, nb, 3) body centres of mass
    R: np.ndarray  #: (T, nb, 3, 3) body orientations
    M: np.ndarray | None = None  #: (T, nv, nv) [Φ_q; S]
    J: np.ndarray | None = None  #: (T, 6, nv) joint Jacobians (world, ``data.J``)
    G: np.ndarray | None = None  #: (T, 3, n_i, nv) ∂(ZMP_k)/∂q_{k+s-1}, s = 0, 1, 2
    zmp: np.ndarray | None = None  #: (T, 2) the ZMP of the sampled motion [m]
    terms: tuple | None = None  #: the ZMP's intermediate terms, for G
    H: np.ndarray | None = None  #: (T, njoints, 4, 4) joint placements of a sweep without Jacobians

    def merit(self) -> float:
        return float(np.sum(self.phi**2) + np.sum(self.zmp_error**2))


#: model id -> (model, its BodySet, its BatchKinematics): made once per robot model in a process
#: (Talos: 2.3 ms, at every solver a replan makes for each walk it tries). Models are not changed
#: once loaded; the entry holds its model, so that id is not reused while it is cached.
_MODEL_TABLES: dict = {}


def model_tables(model) -> tuple[BodySet, BatchKinematics]:
    """(``BodySet.of(model)``, ``BatchKinematics(model)``), made once per model."""
    entry = _MODEL_TABLES.get(id(model))
    if entry is None or entry[0] is not model:
        entry = _MODEL_TABLES[id(model)] = (model, BodySet.of(model), BatchKinematics(model))
    return entry[1], entry[2]


class BvpSolver:
    """Full-space Newton on [Φ; ZMP error] at every node of the grid ``t``."""

    def __init__(self, dae: DaeSystem, t: np.ndarray, *, tol: float = 1e-10, constraint_tol: float = 1e-13,
                 max_iter: int = 40, start_tol: float = 1e-5, stride: int = 4, top_stride: int = 64,
                 progress: Callable[[str], None] | None = None, precheck: Callable[[Nodes], None] | None = None):
        self.dae = dae
        self.t = t
        self.h = float(t[1] - t[0])
        self.tol = tol  #: on ``max |ZMP - ZMP_ref|`` [m]
        self.constraint_tol = constraint_tol  #: on ``max |Φ|`` [m, rad]
        self.max_iter = max_iter
        self.start_tol = start_tol  #: position analysis tolerance of the starting configurations
        self.stride = stride  #: nodes between the starting configurations projected first
        self.top_stride = top_stride  #: nodes between those solved one by one
        self.progress = progress or (lambda msg: None)
        self.precheck = precheck  #: called with the initial guess's nodes, before any Newton step
        self.ref, self.zmp_ref = dae.references(t)
        self.bodies, self.kinematics = model_tables(dae.model)
        self.n_i = dae.n_i
        self.blocks = BlockSolver.of(dae.constraints.jacobian_pattern())  #: [Φ_q; S] x = r, block by block
        gait = dae.gait
        #: ZMP plane height per node (stairs), None on flat ground
        self.zmp_plane = None if gait.flat else gait.zmp_plane(t).pos[:, 0]

    # ------------------------------------------------------------------ nodes
    def start(self, chi: np.ndarray) -> tuple[np.ndarray, tuple]:
        """Starting configurations at χ = ``chi`` (T, n_i), to ``start_tol``, and their kinematics
        and constraints (H, J, Φ, χ(q), [Φ_q; S]) for :meth:`sweep`.

        The paper's position analysis (eqs. 15-16), node after node from the previous one (the
        first from the neutral posture), at every ``top_stride``-th node only; a cubic spline
        through them to every ``stride``-th node, there Newton on [Φ; χ(q) - χ] at those nodes at
        once; a cubic spline through those to every node, and the same Newton at all nodes at once
        (Talos: 29, 461 and 1841 nodes; the last Newton is done at its first check there). If the
        Newton at every ``stride``-th node fails (a leg near its reach between the top nodes), the
        position analysis solves those nodes one by one instead.
        """
        T = len(self.t)

        def grid(step):
            return np.unique(np.r_[np.arange(0, T, step), T - 1])

        top, mid = grid(self.top_stride), grid(self.stride)
        # Cubic splines, coordinate by coordinate, back onto the manifold (unit quaternions): much
        # closer to Φ = 0 than geodesics between neighbours (docs/notes/planner.md).
        try:
            q_mid = self._project(self._spline(top, self._one_by_one(top, chi), mid), mid, chi)[0]
        except PositionAnalysisError:  # a leg near its reach between top nodes: every mid node, one by one
            q_mid = self._one_by_one(mid, chi)
        return self._project(self._spline(mid, q_mid, np.arange(T)), np.arange(T), chi)

    def _one_by_one(self, nodes: np.ndarray, chi: np.ndarray) -> np.ndarray:
        """The paper's position analysis at ``nodes``, each from the previous one's solution."""
        dae = self.dae
        out = np.empty((nodes.size, dae.model.nq))
        guess = dae.robot.q_neutral
        tol, dae.tol = dae.tol, self.start_tol
        try:
            for i, k in enumerate(nodes):
                out[i] = guess = dae.position_analysis(chi[k], self.ref.pos[k], guess, self.t[k])
        finally:
            dae.tol = tol
        return out

    def _spline(self, nodes: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
        return self.kinematics.normalize(CubicSpline(nodes, q, axis=0)(at))

    def _projection_step(self, q: np.ndarray, M: np.ndarray, F: np.ndarray) -> np.ndarray | None:
        """One Newton step on [Φ; χ(q) - χ] = 0 at every node at once (F its residual, (n, nq), with
        the Jacobians M = [Φ_q; S]): the nodes' new configurations, or None where Newton must stop (a
        singular block, a non-finite step or one over 10 rad/m: the position analysis failed)."""
        try:
            dq = self.blocks.solve(M, -F[:, :, None])[..., 0]
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(dq)) or np.max(np.abs(dq)) > 10.0:
            return None
        return self.kinematics.integrate(q, dq)

    def _project(self, q: np.ndarray, nodes: np.ndarray, chi: np.ndarray) -> tuple[np.ndarray, tuple]:
        """Newton on [Φ; χ(q) - χ] = 0 at ``nodes`` at once from q (len(nodes), nq), to ``start_tol``."""
        dae, c = self.dae, self.dae.constraints
        ref, t, chi = self.ref.pos[nodes], self.t[nodes], chi[nodes]
        for _ in range(dae.max_iter):
            H, J = self.kinematics(q, True)
            phi, chi_q, M = c.evaluate_stacked(q, H, ref, J, t)
            F = np.concatenate([phi, chi_q - chi], axis=1)
            err = np.max(np.abs(F), axis=1)
            if np.max(err) <= self.start_tol:
                return q, (H, J, phi, chi_q, M)
            q = self._projection_step(q, M, F)
            if q is None:
                break
        k = int(np.argmax(err))
        cause = dae.reach_diagnosis(chi[k], ref[k], t[k])
        raise PositionAnalysisError(f"position analysis failed at t = {t[k]:.3f} s: {cause}", cause)

    def sweep(self, q: np.ndarray, jacobians: bool, known: tuple | None = None,
              placements: np.ndarray | None = None) -> Nodes:
        """Kinematics of all nodes at once (:class:`~walkgen.planner.kinematics.BatchKinematics`),
        then Φ, χ, body poses, the ZMP and (``jacobians``) [Φ_q; S] and the joint Jacobians, also for
        all nodes at once. The ZMP's Jacobian G is left to :meth:`zmp_jacobian`: only a point Newton
        steps from needs it. ``known``: (H, J, Φ, χ, [Φ_q; S]) at q already (:meth:`start`'s);
        ``placements``: H at q already (the rest is computed)."""
        c, bodies = self.dae.constraints, self.bodies
        if known is None:
            if placements is None:
                H, J = self.kinematics(q, jacobians)
            else:
                H, J = placements, self.kinematics.jacobians(placements) if jacobians else None
            phi, chi, M = c.evaluate_stacked(q, H, self.ref.pos, J, self.t)
        else:
            H, J, phi, chi, M = known
        ids = list(bodies.joint_ids)
        Hb = H[:, ids]
        p, R = Hb[..., :3, 3], Hb[..., :3, :3]
        centres = bodies.centres(p, R)
        zmp, terms = zmp_terms(bodies, centres, R, self.h, self.zmp_plane)
        M = M if jacobians else None
        nodes = Nodes(q, chi, phi, zmp[:, :self.n_i] - self.zmp_ref.pos[:, :self.n_i], centres, R, M, J)
        nodes.zmp, nodes.terms = zmp, terms
        nodes.H = None if jacobians else H  # (memory: kept only for Jacobians added later)
        return nodes

    def add_jacobians(self, nodes: Nodes) -> None:
        """[Φ_q; S] and the joint Jacobians at ``nodes`` swept without them: the same numbers as a
        sweep with them, from the placements kept (:meth:`BatchKinematics.jacobians`), without the
        placements, the body poses and the ZMP again."""
        if nodes.H is None or not self.kinematics.vectorised:
            fresh = self.sweep(nodes.q, jacobians=True)
            nodes.M, nodes.J = fresh.M, fresh.J
            return
        J = self.kinematics.jacobians(nodes.H)
        _, _, M = self.dae.constraints.evaluate_stacked(nodes.q, nodes.H, self.ref.pos, J, self.t)
        nodes.M, nodes.J, nodes.H = M, J, None

    def zmp_jacobian(self, nodes: Nodes) -> np.ndarray:
        """G (T, 3, n_i, nv) = ∂(ZMP_k)/∂q_{k+s-1} at ``nodes`` (a sweep with ``jacobians``)."""
        return zmp_configuration_jacobian_of_terms(self.bodies, nodes.c, nodes.zmp, nodes.terms, nodes.J, self.h,
                                                   rows=self.n_i)

    def out_of_reach(self, chi: np.ndarray) -> tuple | None:
        """(time [s], cause) of the node where the base at χ = ``chi`` (T, n_i) puts a foot
        farthest beyond its leg's reach, or None if every leg reaches its foot, or if a hip is more
        than a leg's reach beyond it (a Newton step that diverged, not a leg that cannot follow: a
        G1 replan's full step once put the base 20 m away, and that was reported as the leg's fault)."""
        hips, ankles = self.dae.hip_ankle_targets(self.t)
        excess = np.full(len(self.t), -np.inf)
        for side in hips:
            hip = hips[side].copy()
            hip[:, :self.n_i] += chi
            excess = np.maximum(excess, np.linalg.norm(hip - ankles[side], axis=1) - self.dae.robot.leg_reach)
        k = int(np.argmax(excess))
        if not 0 < excess[k] <= self.dae.robot.leg_reach:
            return None
        return float(self.t[k]), self.dae.reach_diagnosis(chi[k], self.ref.pos[k], self.t[k])

    # ------------------------------------------------------------------ Newton matrix
    def newton_step(self, nodes: Nodes) -> np.ndarray:
        """Eliminate Φ's rows node by node and factor the block-tridiagonal system in Δχ.

        Returns Δq (T, nv), the Newton step.
        """
        T, ni, m = len(self.t), self.n_i, self.dae.constraints.m
        rhs = np.zeros((T, self.dae.model.nv, 1 + ni))
        rhs[:, :m, 0] = -nodes.phi
        rhs[:, m:, 1:] = np.eye(ni)
        try:
            X = self.blocks.solve(nodes.M, rhs)  # (T, nv, 1 + ni): block by block
        except np.linalg.LinAlgError:
            raise PositionAnalysisError("singular [Φ_q; S] at some node: a leg is straight", "singular") from None
        a, Nk = X[:, :, 0], X[:, :, 1:]  # Φ_q a = -Φ, S a = 0; Nk = ∂q/∂χ along Φ = const
        G = nodes.G  # (T, 3, ni, nv)
        idx = np.clip(np.arange(T)[:, None] + np.arange(-1, 2)[None, :], 0, T - 1)
        B = G @ Nk[idx]  # (T, 3, ni, ni): ∂zmp_k/∂χ_{k+s-1}
        rows = np.broadcast_to((np.arange(T)[:, None, None, None] * ni + np.arange(ni)[None, None, :, None]),
                               B.shape)
        cols = np.broadcast_to(idx[:, :, None, None] * ni + np.arange(ni)[None, None, None, :], B.shape)
        keep = np.ones((T, 3), bool)
        keep[0, 0] = keep[-1, 2] = False  # folded ghosts (zero blocks that would duplicate a column)
        A = sp.csc_matrix((B[keep].ravel(), (rows[keep].ravel(), cols[keep].ravel())), shape=(T * ni, T * ni))
        try:
            lu = spla.splu(A)
        except RuntimeError as exc:
            raise PositionAnalysisError(f"singular Newton matrix ({exc})", "singular") from None

        rhs = -nodes.zmp_error - np.einsum("ksrv,ksv->kr", G, a[idx])
        dchi = lu.solve(rhs.ravel()).reshape(T, ni)
        return a + (Nk @ dchi[:, :, None])[..., 0]

    def trial(self, nodes: Nodes, dq: np.ndarray, alpha: float, jacobians: bool) -> Nodes:
        """The line search's trial point: ``nodes`` moved by ``alpha`` times the Newton step ``dq``
        (a subclass with unknowns besides q, :mod:`walkgen.planner.replan`, moves those too)."""
        return self.sweep(self.kinematics.integrate(nodes.q, alpha * dq), jacobians=jacobians)

    # ------------------------------------------------------------------ Newton
    #: the first sweep without Jacobians (added by :meth:`add_jacobians` if a step needs them): for a
    #: start that is often the solution already (a replan's warm start: the plan's own motion)
    lazy_jacobians = False
    #: G is kept for a step predicted to converge with this margin (the prediction is rough: up to
    #: 25× optimistic measured)
    stale_margin = 10.0

    def solve(self, chi0: np.ndarray) -> tuple[Nodes, BvpReport]:
        """Newton from the configurations at χ = ``chi0`` (T, n_i)."""
        start = time.perf_counter()
        report = BvpReport()
        try:
            q0, known = self.start(chi0)
        except PositionAnalysisError as exc:
            raise ConvergenceError(f"bvp: the initial guess is not feasible: {exc}", 0, float("nan")) from None
        # the start's last kinematics, not again; a start likely to be the solution leaves the
        # Jacobians until a step needs them (:attr:`lazy_jacobians`)
        nodes = self.sweep(q0, jacobians=known is not None or not self.lazy_jacobians, known=known)
        del known  # (memory: the start's kinematics and constraint Jacobians)
        report.sweeps += 1
        if self.precheck is not None:
            self.precheck(nodes)
        err, worst, fresh_G = np.inf, 0, None
        for it in range(self.max_iter + 1):
            err = float(np.max(np.abs(nodes.zmp_error)))
            err_phi = float(np.max(np.abs(nodes.phi)))
            worst = int(np.argmax(np.max(np.abs(nodes.zmp_error), axis=1)))
            report.residual_history.append(err)
            report.constraint_history.append(err_phi)
            self.progress(f"  newton {it:2d}: max |zmp - zmp_ref| = {err:.3e} m (worst at t = {self.t[worst]:.3f} s), "
                          f"max |Φ| = {err_phi:.1e}")
            if err <= self.tol and err_phi <= self.constraint_tol:
                report.iterations = it
                report.seconds = time.perf_counter() - start
                return nodes, report
            if it == self.max_iter:
                break
            if nodes.M is None:  # the last trial was predicted to converge and did not: its Jacobians now
                self.add_jacobians(nodes)
            h = report.residual_history, report.constraint_history
            # Newton converges quadratically, e' ≈ (e / e_prev²) e². A step with the previous point's
            # ZMP Jacobian G instead (Φ's rows and the elimination still exact) converges about as
            # e' ≈ (e / e_prev) e: if that predicts convergence with a 10× margin, G is kept (G is
            # most of a sweep's time). Only a G computed at the previous point, once.
            stale = (fresh_G is not None and len(h[0]) > 1
                     and h[0][-1] * (h[0][-1] / max(h[0][-2], 1e-300)) <= self.tol / self.stale_margin)
            if stale:
                nodes.G, fresh_G = fresh_G, None
            else:
                nodes.G = fresh_G = self.zmp_jacobian(nodes)
                nodes.terms = None  # only G needed them (memory)
                report.zmp_jacobians += 1
            try:
                dq = self.newton_step(nodes)
            except PositionAnalysisError as exc:
                raise ConvergenceError(f"bvp: {exc} at iteration {it}", it, err) from None
            report.jacobians += 1
            merit = nodes.merit()
            # If the step is predicted to converge with a 10× margin, the trial's Jacobians would not
            # be used: the trial sweep skips them.
            final = len(h[0]) > 1 and all(
                e * (e / max(ep, 1e-300)) ** p <= tol / 10 for e, ep, tol, p in
                ((h[0][-1], h[0][-2], self.tol, 1 if stale else 2), (h[1][-1], h[1][-2], self.constraint_tol, 2)))
            alpha, accepted, full_step_chi = 1.0, False, None
            while alpha >= 1.0 / 1024:
                trial = self.trial(nodes, dq, alpha, jacobians=not (final and alpha == 1.0))
                report.sweeps += 1
                tm = trial.merit()
                if full_step_chi is None:
                    full_step_chi = trial.chi
                # a trial within both tolerances is the answer, decrease or not: at the round-off
                # floor (the ZMP's 1e-12 m, Φ's last 1e-13 to go) the merit may not decrease
                done = (float(np.max(np.abs(trial.zmp_error))) <= self.tol
                        and float(np.max(np.abs(trial.phi))) <= self.constraint_tol)
                if np.isfinite(tm) and (tm <= (1 - 1e-4 * alpha) * merit or done):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                raise ConvergenceError(
                    f"bvp: the line search found no decrease at iteration {it}: max ZMP error {err:.3e} m "
                    f"at t = {self.t[worst]:.3f} s", it, err,
                    reach=None if full_step_chi is None else self.out_of_reach(full_step_chi), at=float(self.t[worst]))
            report.step_history.append(alpha)
            nodes = trial
        raise ConvergenceError(
            f"bvp: no convergence in {self.max_iter} Newton iterations: max ZMP error {err:.3e} m at "
            f"t = {self.t[worst]:.3f} s (tolerance {self.tol:.1e} m)", self.max_iter, err, at=float(self.t[worst]))


class BlockSolver:
    """``solve(M, R)``: X with M[k] @ X[k] = R[k] for stacks M (T, n, n), R (T, n, r), with one
    sparsity pattern.

    At every node the full-space Newton solves M_k X_k = R_k with M_k = [Φ_q; S] (nv x nv, nv up to
    ~40). The rows of a sole's constraints touch only the base's and that leg's joints, a held
    joint's posture row only that joint, the base's rows only the base: permuted to block lower
    triangular form (Dulmage-Mendelsohn: a perfect matching of rows to columns, then the strongly
    connected components of the resulting graph) M is the base's 6 x 6 block, then one 6 x 6 block
    per leg and 1 x 1 blocks for the held joints on Talos. Batched LAPACK pays ~10-20 µs per matrix
    at nv = 18-38 against ~1 µs at 6: solving the blocks in order, those of equal size at the same
    depth stacked into one call, is the same solution for a fraction of the time (exact elimination,
    not an approximation; round-off differs).

    The pattern is structural (:meth:`~walkgen.planner.constraints.DrivingConstraints.jacobian_pattern`:
    a frame's rows are zero outside its supporting joints' columns, by construction); entries outside
    it are not read. Below :attr:`SMALL` rows the matrices are solved whole: gathering the blocks
    costs more than it saves there (the planar robot's 9 x 9)."""

    SMALL = 12  #: matrices up to this size are solved whole
    _analysed: dict = {}  #: pattern (shape, bytes) -> levels: a replan makes a solver per walk it tries

    @classmethod
    def of(cls, pattern: np.ndarray) -> BlockSolver:
        """The solver of ``pattern``, its analysis (a function of the pattern alone) done once per
        pattern in a process."""
        pattern = np.asarray(pattern, dtype=bool)
        key = (pattern.shape, pattern.tobytes())
        out = cls.__new__(cls)
        out.pattern = pattern
        if key not in cls._analysed:
            cls._analysed[key] = cls(pattern).levels
        out.levels = cls._analysed[key]
        return out

    def __init__(self, pattern: np.ndarray):
        """``pattern`` (n, n) bool: where the matrices may be nonzero."""
        self.pattern = np.asarray(pattern, dtype=bool)
        self.levels = []  # per depth: [(rows (b, s), cols (b, s), earlier cols (e,)) per block size s]
        self._analyse(self.pattern)

    def solve(self, M: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Raises ``np.linalg.LinAlgError`` if a diagonal block is singular at some node."""
        T = M.shape[0]
        X = np.empty((T, M.shape[2], R.shape[2]))
        for level in self.levels:
            for rows, cols, known in level:
                b, s = rows.shape
                A = M[:, rows[:, :, None], cols[:, None, :]]  # (T, b, s, s)
                rhs = R[:, rows]  # (T, b, s, r)
                if known.size:
                    rhs = rhs - M[:, rows[:, :, None], known[None, None, :]] @ X[:, known][:, None]
                if s == 1:
                    if not np.all(A):
                        raise np.linalg.LinAlgError("singular matrix")
                    x = rhs / A
                else:
                    x = np.linalg.solve(A, rhs)
                X[:, cols] = x
        return X

    def _analyse(self, pattern: np.ndarray) -> None:
        n = pattern.shape[0]
        match = maximum_bipartite_matching(sp.csr_matrix(pattern.astype(np.int8)), perm_type="column")
        # Structurally singular: one block, LAPACK reports it. Small (up to SMALL): one block too, as
        # gathering the blocks costs more than one LAPACK call saves (docs/notes/planner.md).
        if np.any(match < 0) or n <= self.SMALL:
            self.levels = [[(np.arange(n)[None], np.arange(n)[None], np.arange(0))]]
            return
        # Row i is matched to column match[i]; node i depends on node j if row i uses column match[j].
        dep = pattern[:, match]  # dep[i, j]: row i uses the column matched to row j
        ncomp, label = connected_components(sp.csr_matrix(dep.astype(np.int8)), directed=True, connection="strong")
        members = [np.flatnonzero(label == c) for c in range(ncomp)]
        depth = np.full(ncomp, -1)

        def depth_of(c):  # longest chain of components c depends on
            if depth[c] < 0:
                others = {int(label[j]) for i in members[c] for j in np.flatnonzero(dep[i])} - {c}
                depth[c] = 1 + max((depth_of(o) for o in others), default=-1)
            return depth[c]

        for c in range(ncomp):
            depth_of(c)
        self.levels = []
        for d in range(int(depth.max()) + 1):
            groups = {}
            for c in np.flatnonzero(depth == d):
                groups.setdefault(members[c].size, []).append(members[c])
            level = []
            for _size, blocks in sorted(groups.items()):
                rows = np.array(blocks)  # (b, s) row indices
                cols = match[rows]
                used = np.flatnonzero(np.any(pattern[rows.ravel()], axis=0))
                known = np.setdiff1d(used, cols.ravel())
                level.append((rows, cols, known))
            self.levels.append(level)
