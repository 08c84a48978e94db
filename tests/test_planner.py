"""The DAE planner: the gait references' derivatives, the standing start, the
whole-horizon (bvp) plan's physics on 2-, 4- and 10-step walks, and the forward integration's
honest divergence."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from walkgen.errors import DivergenceError
from walkgen.geometry import GRAVITY as G
from walkgen.planner import WalkDescription, plan_walk
from walkgen.planner.api import make_dae, standing_guess
from walkgen.planner.plan import read_plan_csv

RNG = np.random.default_rng(11)


@pytest.fixture(scope="module")
def dae():
    return make_dae(WalkDescription())


# ---------------------------------------------------------------------- references
# Φ_q, γ and the ZMP rows are checked by finite differences on every robot in test_derivatives.py.


def test_gait_references_have_consistent_derivatives():
    """Analytic first and second derivatives of every driving constraint and of the ZMP:
    integrating the derivative (trapezoid rule, exact to O(h^2) even across the references'
    jerk steps) gives back the function."""
    from scipy.integrate import cumulative_trapezoid

    dae = make_dae(WalkDescription())
    t = np.linspace(0.0, dae.gait.duration, 54001)
    for traj in (dae.constraints.references(t), dae.gait.zmp(t)):
        pos = traj.pos[0] + cumulative_trapezoid(traj.vel, t, axis=0, initial=0)
        vel = traj.vel[0] + cumulative_trapezoid(traj.acc, t, axis=0, initial=0)
        assert np.max(np.abs(pos - traj.pos)) < 1e-7
        assert np.max(np.abs(vel - traj.vel)) < 1e-5
        assert np.max(np.abs(traj.acc)) > 1.0  # the references do move


def test_swing_feet_start_and_stop_at_rest():
    dae = make_dae(WalkDescription())
    g = dae.gait
    for ph in (p for p in g.phases if p.kind == "single"):
        for tt in (ph.t0, ph.t1):
            for eps in (-1e-9, 1e-9):
                tr = g.sole(ph.swing, np.array([tt + eps]))
                assert np.max(np.abs(tr.vel)) < 1e-6 and np.max(np.abs(tr.acc)) < 1e-5
        mid = g.sole(ph.swing, np.array([0.5 * (ph.t0 + ph.t1)]))
        assert mid.pos[0, 2] > 0.5 * g.walk.foot_lift


def test_kept_feet_computes_each_sole_once_and_hands_out_copies():
    """Inside gait.kept_feet a sole's pose on the same times is computed once however many of
    sole, sole_yaw and base_yaw read it, each reader gets its own arrays (changing them changes no
    later answer), the same numbers as outside; nothing is kept after the block."""
    dae = make_dae(WalkDescription())
    g = dae.gait
    t = np.linspace(0.0, g.duration, 301)
    fresh = dae.constraints.references(t)  # (itself inside the block)
    calls = []
    foot = type(g)._foot

    def counted(side, tt):
        calls.append(side)
        return foot(g, side, tt)

    g._foot = counted
    try:
        with g.kept_feet():
            first = g.sole("left", t)
            first.pos[:] = np.nan  # a reader changing its arrays
            again = g.sole("left", t)
            assert g.sole_yaw("left", t.copy()).pos.shape == (t.size, 1)  # the same times, another array
            kept = dae.constraints.references(t)
        assert calls == ["left", "right"]  # the left sole once for four reads, the right one once
        assert np.all(np.isfinite(again.pos)) and g._kept is None
        for field in ("pos", "vel", "acc"):
            assert np.array_equal(getattr(kept, field), getattr(fresh, field))
        g.sole("left", t)
        assert calls == ["left", "right", "left"]  # outside the block: computed again
    finally:
        del g._foot


# ---------------------------------------------------------------------- standing start
def test_standing_state_has_com_over_the_desired_zmp(dae):
    """Section 4: zero velocity and acceleration satisfy the ZMP equation."""
    q = standing_guess(dae)
    ref, zmp = dae.references(0.0)
    assert dae.constraint_residual(q, ref.pos[0]) < 1e-10
    com = pin.centerOfMass(dae.model, dae.data, q)
    assert com[0] == pytest.approx(zmp.pos[0, 0], abs=1e-10)
    node = dae.analyse(q, np.zeros(1), ref.vel[0], ref.acc[0], zmp.pos[0])
    assert abs(node.chi_dd()[0]) < 1e-9  # eq. (18) gives zero acceleration there


# ---------------------------------------------------------------------- bvp physics
def _independent_eq2_zmp(robot, table):
    """The paper's eq. (2) with the inertia term, from the plan columns alone (own code)."""
    model = robot.model
    data = model.createData()
    q = table.q()
    bodies = [j for j in range(1, model.njoints) if model.inertias[j].mass > 0]
    pos = np.zeros((len(q), len(bodies), 2))
    ang = np.zeros((len(q), len(bodies)))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        for b, j in enumerate(bodies):
            p = data.oMi[j].act(model.inertias[j].lever)
            pos[k, b] = p[0], p[2]
            R = data.oMi[j].rotation
            ang[k, b] = np.arctan2(R[0, 2], R[0, 0])
    h = table.dt
    acc = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / h**2
    alpha = (ang[2:] - 2 * ang[1:-1] + ang[:-2]) / h**2
    m = np.array([model.inertias[j].mass for j in bodies])
    I = np.array([model.inertias[j].inertia[1, 1] for j in bodies])
    x, z = pos[1:-1, :, 0], pos[1:-1, :, 1]
    fz = m * (acc[..., 1] + G)
    return (np.sum(fz * x - m * acc[..., 0] * z - I * alpha, axis=1)) / np.sum(fz, axis=1)


@pytest.fixture(scope="module")
def two_step_plan(tmp_path_factory):
    plan = plan_walk(WalkDescription(steps=2))
    out = tmp_path_factory.mktemp("two")
    plan.write(out)
    return plan, out / "plan.csv"


@pytest.mark.parametrize("which", ["two_step_plan", "default_plan", "ten_step_plan"])
def test_bvp_plan_physics(which, request, paper_robot):
    plan, csv_path = request.getfixturevalue(which)
    steps = plan.meta["walk"]["steps"]
    # The planner's own measure: ZMP = desired ZMP, constraints hold, at every sample.
    # Newton stops at 1e-10 m; position analysis holds the constraints to 1e-12 (achieved: ZMP
    # 5e-12 - 5e-11 m, constraints 1e-12).
    assert plan.max_zmp_error() <= 1e-10
    assert plan.max_constraint_residual() <= 1e-11
    assert plan.is_consistent(zmp_tol=1e-10, constraint_tol=1e-11)
    # Rest at both ends; the start is a true standing state.
    assert np.max(np.abs(plan.v[0])) < 1e-12 and np.max(np.abs(plan.v[-1])) < 1e-12
    assert abs(plan.a[0, 0]) < 0.01
    # Recomputed from plan.csv alone by independent code.
    table = read_plan_csv(csv_path)
    zmp = _independent_eq2_zmp(paper_robot, table)
    # Recomputed from 15-digit CSV values: within 7e-11 m of the desired ZMP, 5e-11 m of the planned.
    assert np.max(np.abs(zmp - table.columns["zmp_ref_x"][1:-1])) < 1e-9
    assert np.max(np.abs(zmp - table.columns["zmp_x"][1:-1])) < 1e-9
    # Feet: each stance sole flat on the ground, at least one on the ground at every sample.
    model, data = paper_robot.model, paper_robot.model.createData()
    on_ground = np.zeros((len(table.t), 2), bool)
    for k, q in enumerate(table.q()):
        pin.framesForwardKinematics(model, data, q)
        for s, side in enumerate(("left", "right")):
            M = data.oMf[model.getFrameId(f"{side}_sole")]
            on_ground[k, s] = abs(M.translation[2]) < 1e-9
            if plan.contact[k, s]:
                assert abs(M.translation[2]) < 1e-9 and abs(np.arctan2(M.rotation[0, 2], M.rotation[0, 0])) < 1e-9
    assert on_ground.any(axis=1).all()
    # The walk ends where it was planned, nearly at rest: feet side by side (steps - 1) step
    # lengths ahead, the centre of mass over them (to z_com/g times the remaining acceleration).
    final = (steps - 1) * plan.meta["walk"]["step_length"]
    assert abs(plan.a[-1, 0]) < 0.01
    assert plan.com[-1, 0] == pytest.approx(final, abs=plan.com[-1, 2] / G * 0.01)
    # Newton's budget.
    assert plan.meta["solver"]["newton_iterations"] <= 8


def test_bvp_converges_from_crude_guesses():
    """The crude midpoint guess, and one 0.15 m further off mid-walk: the full-space Newton has no
    inner position analysis to fail, so it takes full steps from both (the old reduced Newton
    needed its line search from the midpoint guess)."""
    from walkgen.planner.api import initial_guess
    from walkgen.planner.bvp import BvpSolver

    dae = make_dae(WalkDescription())
    t = dae.gait.times()
    mid = initial_guess(dae, t, standing_guess(dae), kind="midpoint")
    for chi0 in (mid, mid + 0.15 * np.sin(np.pi * t / t[-1])[:, None]):
        nodes, report = BvpSolver(dae, t).solve(chi0)
        assert report.final_residual <= 1e-10
        assert report.constraint_history[-1] <= 1e-13
        assert report.iterations <= 8  # achieved 5 and 6



def test_a_base_beyond_the_legs_is_out_of_reach_and_a_diverged_one_is_not():
    """The line search's reach check (``out_of_reach``): the pendulum's course reaches; the base
    0.5 m ahead of it takes a leg out of reach (named); 20 m ahead is a Newton step that diverged,
    not a leg that cannot follow: no reach is blamed."""
    from walkgen.planner.api import initial_guess
    from walkgen.planner.bvp import BvpSolver

    dae = make_dae(WalkDescription())
    t = dae.gait.times()
    solver = BvpSolver(dae, t)
    chi = initial_guess(dae, t, standing_guess(dae))
    assert solver.out_of_reach(chi) is None
    blocked = solver.out_of_reach(chi + 0.5)
    assert blocked is not None and "leg is out of reach" in blocked[1]
    assert solver.out_of_reach(chi + 20.0) is None


def test_other_foot_first_swaps_left_and_right(default_plan):
    plan, _ = default_plan
    mirror = plan_walk(WalkDescription(first_foot="right"))
    names = list(plan.coordinate_names)
    swap = [names.index(n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")) for n in names]
    assert np.max(np.abs(mirror.q - plan.q[:, swap])) < 1e-9
    assert np.max(np.abs(mirror.zmp - plan.zmp)) < 1e-9


# ---------------------------------------------------------------------- ivp
@pytest.mark.xdist_group("ivp")
def test_ivp_agrees_with_bvp_while_standing_and_then_diverges(default_plan, ivp_divergence):
    plan, _ = default_plan
    exc = ivp_divergence
    assert isinstance(exc, DivergenceError)
    # It runs away within the first step (single support 1.2 s - 1.8 s) because a leg straightens.
    assert 1.0 < exc.time < 1.9
    assert "leg" in exc.cause
    partial = exc.partial
    # While standing they agree; the bvp plan already leans into the first step, by an amount
    # that decays like e^(-w (t_step - t)) before it, which is 0.2 mm at t = 0 here.
    standing = partial.t <= 0.5
    assert np.max(np.abs(partial.q[standing, 0] - plan.q[: standing.sum(), 0])) < 1e-3  # base x [m]
    assert np.max(np.abs(partial.q[standing, 3:] - plan.q[: standing.sum(), 3:])) < 2e-3  # joints [rad]
    # It did follow the ZMP until the runaway: the samples' ZMP is the continuous solution's
    # to O(h^2) (zero while standing), until the last 0.1 s where the hip accelerates wildly.
    err = partial.zmp_error()
    assert np.max(err[partial.t < 1.2]) < 1e-12
    assert np.max(err[partial.t < exc.time - 0.1]) < 1e-4


def test_one_registry_of_planning_methods():
    """The CLI's --method choices and help are the API's METHODS; an unknown name is refused with
    the valid ones, before any work."""
    from walkgen.cli import build_parser
    from walkgen.errors import ConfigError
    from walkgen.planner import METHODS

    plan_parser = build_parser()._subparsers._group_actions[0].choices["plan"]
    method = next(a for a in plan_parser._actions if a.dest == "method")
    assert method.choices == list(METHODS) == ["bvp", "ivp", "preview", "preview2"]
    assert all(f"{m.name}: {m.summary}" in method.help for m in METHODS.values())
    with pytest.raises(ConfigError, match="unknown method 'newton'.*bvp, ivp, preview, preview2"):
        plan_walk(WalkDescription(), "newton")
