r"""Whole-horizon solution of the paper's DAE: the default method (``--method bvp``).

Forward integration of the ZMP equation diverges (its unstable mode grows like e^{ωt},
ω ≈ √(g/z_com); see ``planner.ivp``). Imposed at every node of a time grid at once, with the
robot at rest at both ends, the same equations form a well-posed boundary-value problem.

Unknowns: the independent coordinates χ_k (base x, and y in 3D) at nodes t_k = k h,
k = 0..N. Central differences give χ̇_k and χ̈_k; rest at both ends (χ̇_0 = χ̇_N = 0) is
imposed through mirrored ghost nodes χ_{-1} = χ_1, χ_{N+1} = χ_{N-1}. At each node the
dependent coordinates follow from position analysis (eqs. 15-16) and the residual is the
ZMP equation of eq. (18), ρ_k(χ_k, χ̇_k, χ̈_k) = 0 [m] (:mod:`planner.dae`).

Newton on R(χ) = [ρ_0 .. ρ_N] with a block-tridiagonal Jacobian: ∂ρ/∂χ̈ is exact (ρ is linear
in χ̈); ∂ρ/∂χ and ∂ρ/∂χ̇ are central differences node by node. The sparse system is solved
by SuperLU (``scipy.sparse.linalg.splu``); a backtracking line search rejects steps that take
a leg out of reach (DESIGN.md: the full first step does).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from planner.dae import DaeSystem, NodeState, PositionAnalysisError
from walkgen.errors import ConvergenceError


@dataclass
class BvpReport:
    """What the Newton iteration did: one entry per iteration."""

    iterations: int = 0
    residual_history: list = field(default_factory=list)  #: max |ρ| [m] before each step
    step_history: list = field(default_factory=list)  #: accepted line-search fraction
    seconds: float = 0.0

    @property
    def final_residual(self) -> float:
        return self.residual_history[-1] if self.residual_history else float("nan")


def finite_differences(chi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """χ̇, χ̈ by central differences with rest at both ends (mirrored ghost nodes)."""
    padded = np.concatenate([chi[1:2], chi, chi[-2:-1]])
    vel = (padded[2:] - padded[:-2]) / (2 * h)
    acc = (padded[2:] - 2 * padded[1:-1] + padded[:-2]) / h**2
    return vel, acc


class BvpSolver:
    """Newton on the ZMP residual at every node of the grid ``t``."""

    def __init__(self, dae: DaeSystem, t: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40,
                 fd_step: float = 1e-6, progress: Callable[[str], None] | None = None):
        self.dae = dae
        self.t = t
        self.h = float(t[1] - t[0])
        self.tol = tol  #: on max |ρ| [m]
        self.max_iter = max_iter
        self.fd_step = fd_step  #: [m] and [m/s]
        self.progress = progress or (lambda msg: None)
        self.ref, self.zmp = dae.references(t)

    # ------------------------------------------------------------------ nodes
    def solve_positions(self, chi: np.ndarray, q_guess: np.ndarray) -> np.ndarray:
        """Position analysis at every node; raises PositionAnalysisError at the first failure."""
        out = np.empty_like(q_guess)
        for k in range(len(self.t)):
            out[k] = self.dae.position_analysis(chi[k], self.ref.pos[k], q_guess[k], self.t[k])
        return out

    def node_states(self, chi: np.ndarray, q: np.ndarray) -> tuple[list[NodeState], np.ndarray, np.ndarray]:
        vel, acc = finite_differences(chi, self.h)
        states = [self.dae.analyse(q[k], vel[k], self.ref.vel[k], self.ref.acc[k], self.zmp.pos[k])
                  for k in range(len(self.t))]
        return states, vel, acc

    def residual(self, states: list[NodeState], acc: np.ndarray) -> np.ndarray:
        return np.array([s.rho(a) for s, a in zip(states, acc)])

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, chi, q, states, vel, acc) -> sp.csc_matrix:
        """Block-tridiagonal ∂R/∂χ, (N+1) n_i square."""
        n, ni, h, e = len(self.t), self.dae.n_i, self.h, self.fd_step
        dae = self.dae
        d_x = np.empty((n, ni, ni))  # ∂ρ_k/∂χ_k at fixed χ̇, χ̈
        d_v = np.empty((n, ni, ni))  # ∂ρ_k/∂χ̇_k
        d_a = np.empty((n, ni, ni))  # ∂ρ_k/∂χ̈_k (exact)
        for k in range(n):
            s = states[k]
            d_a[k] = s.rho_A
            for j in range(ni):
                step = np.zeros(ni)
                step[j] = e
                pert = []
                for sign in (1.0, -1.0):
                    qk = dae.position_analysis(chi[k] + sign * step, self.ref.pos[k],
                                               q[k] + sign * s.Q_chi @ step, self.t[k])
                    pert.append(dae.analyse(qk, vel[k], self.ref.vel[k], self.ref.acc[k], self.zmp.pos[k]).rho(acc[k]))
                d_x[k, :, j] = (pert[0] - pert[1]) / (2 * e)
                pert = [dae.analyse(q[k], vel[k] + sign * step, self.ref.vel[k], self.ref.acc[k],
                                    self.zmp.pos[k]).rho(acc[k]) for sign in (1.0, -1.0)]
                d_v[k, :, j] = (pert[0] - pert[1]) / (2 * e)
        # R_k depends on χ_{k-1}, χ_k, χ_{k+1} through χ̇_k = (χ_{k+1}-χ_{k-1})/2h and
        # χ̈_k = (χ_{k+1}-2χ_k+χ_{k-1})/h^2; at the ends the ghost node mirrors the neighbour.
        lower = -d_v / (2 * h) + d_a / h**2
        upper = d_v / (2 * h) + d_a / h**2
        diag = d_x - 2 * d_a / h**2
        upper[0] = 2 * d_a[0] / h**2
        lower[-1] = 2 * d_a[-1] / h**2
        rows, cols, vals = [], [], []
        idx = np.arange(ni)
        for k in range(n):
            for kk, block in ((k, diag[k]), (k - 1, lower[k]), (k + 1, upper[k])):
                if 0 <= kk < n:
                    r, c = np.meshgrid(k * ni + idx, kk * ni + idx, indexing="ij")
                    rows.append(r.ravel()), cols.append(c.ravel()), vals.append(block.ravel())
        return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n * ni, n * ni))

    # ------------------------------------------------------------------ Newton
    def solve(self, chi0: np.ndarray, q0: np.ndarray):
        """Newton from χ = ``chi0`` (N+1, n_i), q guesses ``q0``; returns (χ, q, states, report)."""
        start = time.perf_counter()
        report = BvpReport()
        chi = chi0.copy()
        q = self.solve_positions(chi, q0)
        states, vel, acc = self.node_states(chi, q)
        R = self.residual(states, acc)
        for it in range(self.max_iter + 1):
            err = float(np.max(np.abs(R)))
            report.residual_history.append(err)
            worst = int(np.argmax(np.max(np.abs(R), axis=1)))
            self.progress(f"  newton {it:2d}: max |rho| = {err:.3e} m (worst at t = {self.t[worst]:.3f} s)")
            if err <= self.tol:
                report.iterations = it
                report.seconds = time.perf_counter() - start
                return chi, q, states, report
            if it == self.max_iter:
                break
            J = self.jacobian(chi, q, states, vel, acc)
            try:
                delta = spla.splu(J).solve(-R.ravel()).reshape(chi.shape)
            except RuntimeError as exc:  # singular factor
                raise ConvergenceError(f"bvp: singular Newton matrix at iteration {it} ({exc})", it, err) from None
            merit = 0.5 * float(np.sum(R**2))
            alpha, accepted = 1.0, False
            while alpha >= 1.0 / 1024:
                trial = chi + alpha * delta
                try:
                    q_trial = self.solve_positions(trial, q + alpha * np.einsum("kij,kj->ki", _Q(states), delta))
                except PositionAnalysisError:
                    alpha *= 0.5
                    continue
                s_trial, v_trial, a_trial = self.node_states(trial, q_trial)
                R_trial = self.residual(s_trial, a_trial)
                if 0.5 * float(np.sum(R_trial**2)) <= (1 - 1e-4 * alpha) * merit:
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                raise ConvergenceError(
                    f"bvp: the line search found no decrease at iteration {it}: max |rho| = {err:.3e} m at "
                    f"t = {self.t[worst]:.3f} s", it, err)
            report.step_history.append(alpha)
            chi, q, states, vel, acc, R = trial, q_trial, s_trial, v_trial, a_trial, R_trial
        raise ConvergenceError(
            f"bvp: no convergence in {self.max_iter} Newton iterations: max |rho| = {err:.3e} m at "
            f"t = {self.t[worst]:.3f} s (tolerance {self.tol:.1e} m)", self.max_iter, err)


def _Q(states: list[NodeState]) -> np.ndarray:
    return np.stack([s.Q_chi for s in states])
