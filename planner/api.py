"""Plan a walk: walk description -> gait references -> DAE solution -> :class:`Plan`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from walkgen.errors import ConfigError, ConvergenceError, DivergenceError, ResourceError, RobotFileError
from walkgen.geometry import GRAVITY
from walkgen.inputs import describe
from walkgen.models.conventions import STRAIGHT_KNEE
from walkgen.models.registry import load_robot
from walkgen.models.robot import Robot
from walkgen.planner import bvp, ivp
from walkgen.planner.commands import names_the_command
from walkgen.planner.dae import DaeSystem
from walkgen.planner.discrete import BodySet, discrete_zmp, finite_difference_velocity
from walkgen.planner.effort import effort_report, feedforward_torques
from walkgen.planner.feasibility import (
    check_ground_force,
    check_joint_limits,
    check_pendulum,
    check_walk,
    name_the_stall,
    refuse_blocked_by_reach,
)
from walkgen.planner.gait import GaitReference
from walkgen.planner.kinematics import BatchKinematics
from walkgen.planner.plan import Plan
from walkgen.planner.preview import plan_preview
from walkgen.planner.terrain import floor_box
from walkgen.planner.tolerance import tolerances
from walkgen.planner.walk import WalkDescription

#: joints a sole's position and orientation need between the base and the sole (3D robots)
LEG_JOINTS_NEEDED = 6


def check_legs(robot: Robot) -> None:
    """Refuse a robot that does not have two legs, each its own chain of at least
    :data:`LEG_JOINTS_NEEDED` joints from the base to its sole (an arm, a quadruped's legs of three
    joints), or that stands on a straight knee: :class:`~walkgen.errors.RobotFileError` in terms of
    the robot file, before the DAE is set up (whose row count would not match, or whose standing
    state's Newton matrix would be singular)."""
    where = f"robot file {robot.file!r}" if robot.file else f"robot {robot.name!r}"
    if not robot.planar:
        _check_two_chains(robot, where)
    _check_knees_bent(robot, where)
    if not robot.planar:
        _check_legs_move_their_soles(robot, where)
    check_posture_limits(robot)


#: the smallest singular value of a leg's Jacobian (its sole's twist against its planned joints, at the
#: posture) over the largest, below which the leg cannot move its sole every way: Talos, the G1 and
#: Romeo stand at 0.05-0.06; a leg with two parallel axes where a third is needed (a loop-cut Cassie) 1e-5
LEG_DEXTERITY_MIN = 1e-3


def _check_legs_move_their_soles(robot: Robot, where: str) -> None:
    """A leg of six joints that cannot turn or move its sole in some direction at the posture (two
    parallel axes where the sole needs three): the standing state's Newton stalls ("standing state
    not found, residual 1.72"), naming no cause."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    for side, frame in robot.sole_frames.items():
        fid = model.getFrameId(frame)
        joints = _leg_joints(robot, side)
        jac = pin.computeFrameJacobian(model, data, robot.q_neutral, fid, pin.LOCAL)[:, [model.joints[j].idx_v
                                                                                         for j in joints]]
        sv = np.linalg.svd(jac, compute_uv=False)
        if sv.size and sv[-1] < LEG_DEXTERITY_MIN * sv[0]:
            raise RobotFileError(f"{where}: the {side} leg's joints ({', '.join(model.names[j] for j in joints)}) "
                                 f"cannot move its sole in every direction at the standing posture: their Jacobian's "
                                 f"smallest singular value is {sv[-1] / sv[0]:.1e} of its largest (two axes "
                                 f"parallel where the sole needs three, or a joint that does not move it); the "
                                 f"planner solves each leg's joints from its sole's position and orientation")


def check_posture_limits(robot: Robot) -> None:
    """Refuse a standing posture past the URDF's joint limits (:class:`RobotFileError` naming the joints):
    every plan starts and ends there, so a plan refused it after its whole solve, advising a walk's
    changes that cannot help."""
    beyond = robot.joints_beyond_limits(robot.q_neutral)
    if beyond:
        raise RobotFileError(f"robot {robot.name!r}: its standing posture puts joints beyond their URDF limits: "
                             + ", ".join(f"{j} by {e:.3f}" for j, e in beyond.items())
                             + "; change the posture (posture.angles, posture.knees, an SRDF state) or, if the URDF's "
                               "limits are wrong, fix them in a copy")


def _check_knees_bent(robot: Robot, where: str) -> None:
    """A straight knee is a singularity of the leg: its Jacobian loses the rank that changes the leg's
    length, so no Newton step of the standing state (eqs. (14)-(16)) can lower or raise the base."""
    for side, knee in (robot.knees or {}).items():
        flexion = knee.direction * (knee.standing - knee.straight)
        if abs(flexion) >= STRAIGHT_KNEE:
            continue
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
        height = (data.oMf[robot.frame_id(robot.base_frame)].translation[2]
                  - np.mean([data.oMf[robot.frame_id(f)].translation[2] for f in robot.sole_frames.values()]))
        raise RobotFileError(
            f"{where}: the {side} knee {knee.joint!r} is straight standing (flexed {flexion:+.3f} rad from its "
            f"straight angle {knee.straight + 0.0:+.3f} rad; at least {STRAIGHT_KNEE} rad needed): a straight knee "
            f"is a singularity of the leg, where the planner cannot change the leg's length; bend the knees: "
            f"posture.base_height a few centimetres below this posture's base height {height:.3f} m, with "
            f"posture.knees, or an SRDF state or posture.angles with them bent")


def _leg_joints(robot: Robot, side: str) -> list[int]:
    """The ids of the joints the planner moves between the base and the ``side`` sole (the root's
    and those held at the posture left out), base to sole."""
    model = robot.model
    foot = model.frames[model.getFrameId(robot.sole_frames[side])].parentJoint
    return [j for j in model.supports[foot] if j > robot.root.n_joints and model.names[j] not in robot.posture_joints]


def _check_two_chains(robot: Robot, where: str) -> None:
    model = robot.model
    chains = {side: [model.names[j] for j in _leg_joints(robot, side)] for side in robot.sole_frames}
    shared = [j for j in chains["left"] if j in chains["right"]]
    if shared:
        raise RobotFileError(f"{where}: the left and right soles hang from the same joints ({', '.join(shared[:3])}"
                             f"{' …' if len(shared) > 3 else ''}): walking needs two legs, each its own chain of "
                             f"joints from the base to its sole (is this a robot with two legs?)")
    for side, chain in chains.items():
        if len(chain) > LEG_JOINTS_NEEDED:  # (a ValueError of the constraints' count before)
            raise RobotFileError(f"{where}: the {side} leg has {len(chain)} joints between the base and its sole "
                                 f"({', '.join(chain)}); the planner solves a leg's {LEG_JOINTS_NEEDED} joints from "
                                 f"its sole's position and orientation, so more make the leg redundant: list the "
                                 f"{LEG_JOINTS_NEEDED} of each leg to plan in [legs] planned (the others are held at "
                                 f"the posture)")
        if len(chain) < LEG_JOINTS_NEEDED:
            raise RobotFileError(f"{where}: the {side} leg has {len(chain)} joint{'s' if len(chain) != 1 else ''} "
                                 f"between the base and its sole ({', '.join(chain) or 'none'}); placing a sole "
                                 f"(position and orientation) needs {LEG_JOINTS_NEEDED} (is this a robot with "
                                 f"two legs?)")


def make_dae(walk: WalkDescription, robot: Robot | None = None) -> DaeSystem:
    robot = robot or load_robot(walk.robot)
    check_legs(robot)
    gait = GaitReference(walk, robot.foot_lateral, (robot.sole_length, robot.sole_width))
    return DaeSystem(robot, gait, posture_joints=robot.posture_joints)


#: [m, rad] the driving constraints' requested tolerance (``BvpSolver``'s default)
CONSTRAINT_TOL = 1e-13


def walk_extent(dae: DaeSystem) -> float:
    """[m] how far from the origin the bodies go: the farthest sole position, plus the leg's reach."""
    g = dae.gait
    points = [(p[0], p[1]) for p in g.start.values()] + [(fs.x, fs.y) for fs in g.footsteps]
    return float(max(max(abs(x), abs(y)) for x, y in points) + dae.robot.leg_reach)


#: [bytes] memory the bvp solver takes per node and per (velocity coordinate x body), measured
#: (peak resident set size less the imports') on the paper biped (9 x 7) and Talos (38 x 33):
#: see docs/long-walks.md
BYTES_PER_NODE = 7500.0
BYTES_PER_NODE_DOF_BODY = 50.0


def memory_estimate(dae: DaeSystem, nodes: int) -> float:
    """[bytes] the bvp solver's peak memory for ``nodes`` nodes of this robot (:data:`BYTES_PER_NODE`)."""
    # nb: the bodies the solver's per-node arrays hold (those with mass, BodySet) and the universe,
    # as in the fit; not Pinocchio's nbodies, which counts the fixed links a URDF keeps apart
    nv, nb = dae.model.nv, len(BodySet.of(dae.model).mass) + 1
    return nodes * (BYTES_PER_NODE + BYTES_PER_NODE_DOF_BODY * nv * nb)


def available_memory() -> float | None:
    """[bytes] memory available to this process: MemAvailable of /proc/meminfo (None elsewhere)."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def memory_shortfall(dae: DaeSystem, nodes: float) -> tuple[float, float] | None:
    """(needed, available) [bytes] when solving ``nodes`` nodes of this robot would not fit in the
    memory available (:func:`memory_estimate`, :func:`available_memory`), else None."""
    need, have = memory_estimate(dae, nodes), available_memory()
    return (need, have) if have is not None and need > have else None


def check_memory(dae: DaeSystem, t: np.ndarray) -> None:
    """Refuse, before solving, a walk whose solve would not fit in the memory available
    (:class:`~walkgen.errors.ResourceError` with the estimate)."""
    short = memory_shortfall(dae, t.size)
    if short is not None:
        need, have = short
        raise ResourceError(f"this walk has {t.size} nodes; planning it needs about {need / 1e9:.1f} GB "
                            f"({need / t.size / 1e3:.0f} kB a node) and {have / 1e9:.1f} GB are available: plan "
                            f"fewer steps (or a longer sample period), or on a machine with more memory")


def standing_guess(dae: DaeSystem) -> np.ndarray:
    """A bent-knee posture at the prescribed height, then the standing state of Section 4."""
    return dae.standing_state(0.0, dae.robot.q_neutral)


@dataclass(frozen=True)
class PlanningMethod:
    """One way to solve the walk's DAE: an entry of :data:`METHODS`, which :func:`plan_walk`, the
    ``walkgen plan --method`` choices and their help all read."""

    name: str
    summary: str  #: one line for ``walkgen plan --help``
    #: (dae, t, q_stand, tol, progress) -> Plan, after the walk's checks and the standing state
    solve: Callable[[DaeSystem, np.ndarray, np.ndarray, float, Callable[[str], None]], Plan]


@names_the_command
def plan_walk(walk: WalkDescription, method: str = "bvp", *, robot: Robot | None = None,
              progress: Callable[[str], None] | None = None, tol: float = 1e-10,
              horizon: int | None = None) -> Plan:
    """Plan ``walk`` by ``method``, a name in :data:`METHODS`: "bvp" (default), "ivp" (the paper's
    forward integration), "preview" / "preview2" (ZMP preview control on the cart-table model, one
    or two stages). ``horizon``: plan by receding horizons of that many footsteps
    (:mod:`walkgen.planner.receding`, bvp only), for long walks.

    Raises :class:`~walkgen.errors.UnreachableStepError` before solving if a step cannot be
    reached, :class:`~walkgen.errors.ConvergenceError` if Newton stalls, and for "ivp"
    :class:`~walkgen.errors.DivergenceError` (with the plan up to divergence attached).
    """
    if not isinstance(method, str) or method not in METHODS:  # (a list is unhashable: TypeError)
        raise ConfigError(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    if progress is not None and not callable(progress):  # (an array: no truth value; a number: not callable)
        raise ConfigError(f"plan: progress is a function of one message (e.g. print), got {describe(progress)}")
    progress = progress or (lambda msg: None)
    if horizon is not None:
        # here, not at the top: an import cycle (planner -> planner.api)
        from walkgen.planner.receding import plan_receding

        return plan_receding(walk, horizon, robot=robot, method=method, tol=tol, progress=progress)
    start = time.perf_counter()
    dae = make_dae(walk, robot)
    t = dae.gait.times()
    if method == "bvp":
        check_memory(dae, t)
    check_walk(dae, t)
    q_stand = standing_guess(dae)
    try:
        plan = METHODS[method].solve(dae, t, q_stand, tol, progress)
    except DivergenceError as exc:
        if exc.partial is not None:
            exc.partial.meta["timings"] = {"total_s": time.perf_counter() - start}
        raise
    check_joint_limits(dae.robot, plan.t, plan.q, plan.v)
    over = plan.meta["feedforward_effort"]["joints_over_limit"]
    if over:
        ratio = plan.meta["feedforward_effort"]["peak_over_limit_x"]
        progress("warning: the plan's feed-forward torque exceeds the effort limit of "
                 + ", ".join(f"{j} ({ratio[j]:.2f}x)" for j in over) + ": the drives will saturate")
    plan.meta.setdefault("timings", {})["total_s"] = time.perf_counter() - start
    return plan


def _solve_bvp(dae: DaeSystem, t: np.ndarray, q_stand: np.ndarray, tol: float, progress) -> Plan:
    """The whole-horizon Newton (:mod:`walkgen.planner.bvp`) from the pendulum's guess."""
    chi0 = initial_guess(dae, t, q_stand)
    check_pendulum(dae, t, chi0)
    zmp_tol, constraint_tol = tolerances(tol, CONSTRAINT_TOL, walk_extent(dae), dae.gait.walk.base_height,
                                         float(t[1] - t[0]))
    solver = bvp.BvpSolver(dae, t, tol=zmp_tol, constraint_tol=constraint_tol, progress=progress,
                           precheck=lambda nodes: check_ground_force(dae, t, nodes.c))
    try:
        nodes, report = solver.solve(chi0)
    except ConvergenceError as exc:
        if exc.reach is not None:  # the ZMP's course needs the base where the legs cannot follow
            refuse_blocked_by_reach(dae, exc)
        raise name_the_stall(dae, exc) from None
    solver_meta = {"newton_iterations": report.iterations, "newton_matrices": report.jacobians,
                   "residual_history_m": report.residual_history,
                   "line_search_steps": report.step_history, "tolerance_m": zmp_tol,
                   "tolerance_requested_m": tol, "constraint_tolerance": constraint_tol,
                   "nodes": int(t.size), "zmp_definition": "sampled motion, central differences "
                   "(walkgen.planner.discrete)"}
    plan = _assemble(dae, t, nodes.q, "bvp", solver_meta, solved=nodes, references=(solver.ref, solver.zmp_ref))
    plan.meta["timings"] = {"newton_s": report.seconds}
    return plan


def _solve_preview(two_stage: bool):
    """ZMP preview control on the cart-table model (:mod:`walkgen.planner.preview`), then the
    multibody posture that puts the centre of mass on the cart's path."""
    def solve(dae: DaeSystem, t: np.ndarray, q_stand: np.ndarray, tol: float, progress) -> Plan:
        q, solver_meta = plan_preview(dae, t, q_stand, two_stage=two_stage, progress=progress)
        return _assemble(dae, t, q, "preview2" if two_stage else "preview", solver_meta)
    return solve


def _solve_ivp(dae: DaeSystem, t: np.ndarray, q_stand: np.ndarray, tol: float, progress) -> Plan:
    """The paper's forward integration (:mod:`walkgen.planner.ivp`), then its position analysis."""
    chi, chi_d, last, divergence = ivp.integrate(dae, t, q_stand, progress=progress)
    n = last + 1
    q = _reconstruct(dae, t[:n], chi[:n], q_stand)
    solver_meta = {"integrator": "scipy LSODA (Adams/BDF)", "integrated_to_s": float(t[last])}
    if divergence is not None:
        solver_meta["divergence"] = {"time_s": divergence.time, "cause": divergence.cause}
    plan = _assemble(dae, t[:n], q, "ivp", solver_meta)
    if divergence is not None:
        raise DivergenceError(
            f"ivp: forward integration diverged at t = {divergence.time:.3f} s: {divergence.cause}. "
            f"The ZMP equation's unstable mode (growth ~ e^(wt), w = sqrt(g/z_com)) makes forward "
            f"integration run away; use --method bvp (the default).",
            divergence.time, divergence.cause, partial=plan)
    return plan


#: The planning methods by name, in the order the CLI lists them. Adding a method is one entry here.
METHODS: dict[str, PlanningMethod] = {m.name: m for m in (
    PlanningMethod("bvp", "whole-horizon Newton (default)", _solve_bvp),
    PlanningMethod("ivp", "the paper's forward integration", _solve_ivp),
    PlanningMethod("preview", "ZMP preview control on the cart-table model (benchmark)", _solve_preview(False)),
    PlanningMethod("preview2", "two-stage preview control (benchmark)", _solve_preview(True)),
)}


def initial_guess(dae: DaeSystem, t: np.ndarray, q_stand: np.ndarray, kind: str = "lipm") -> np.ndarray:
    r"""Starting χ(t) for Newton.

    ``"lipm"`` (default): the linear inverted pendulum at the standing CoM height z_c, solved
    over the whole horizon like the DAE itself, :math:`\ddot x = (g / z_c)(x - p_{ref})` with
    rest at both ends (a tridiagonal system), shifted by the standing base-CoM offset.
    ``"midpoint"``: the base over the midpoint of the feet (a crude guess: it needs the line search).
    """
    g = dae.gait
    dae.constraints.at(q_stand)
    chi_stand = dae.constraints.independent()
    axes = list(dae.constraints.independent_axes)
    com = pin.centerOfMass(dae.model, dae.data, q_stand)
    if kind == "midpoint":
        mid = 0.5 * (g.sole("left", t).pos + g.sole("right", t).pos)
        return mid[:, axes] - mid[0, axes] + chi_stand
    if kind != "lipm":
        raise ConfigError(f"unknown initial guess {kind!r}; valid: lipm, midpoint")
    h, n = float(t[1] - t[0]), t.size
    w2 = GRAVITY / com[2]
    upper = np.full(n - 1, 1 / h**2)
    lower = upper.copy()
    upper[0] = lower[-1] = 2 / h**2  # mirrored ghost nodes: rest at both ends
    A = sp.diags([lower, np.full(n, -2 / h**2 - w2), upper], [-1, 0, 1], format="csc")
    lu = spla.splu(A)
    p = g.zmp(t).pos
    x = np.column_stack([lu.solve(-w2 * p[:, i]) for i in range(len(axes))])
    yaw = None if dae.robot.planar else g.base_yaw(t).pos[:, 0]
    if yaw is None or not np.any(yaw):
        return x - com[axes] + chi_stand
    # the standing base-CoM offset turns with the base
    d = com[:2] - chi_stand
    offset = np.column_stack([np.cos(yaw) * d[0] - np.sin(yaw) * d[1], np.sin(yaw) * d[0] + np.cos(yaw) * d[1]])
    return x - offset


def _reconstruct(dae: DaeSystem, t, chi, q_start):
    """q from χ(t) by the paper's position analysis (eqs. 15-16)."""
    ref = dae.constraints.references(t)
    out = [q_start]
    for k in range(t.size):
        out.append(dae.position_analysis(chi[k], ref.pos[k], out[-1], t[k]))
    return np.array(out[1:])


def _assemble(dae: DaeSystem, t, q, method: str, solver_meta: dict, solved: bvp.Nodes | None = None,
              references: tuple | None = None) -> Plan:
    """Velocities, accelerations and the ZMP of the sampled motion, as anyone would recompute them.

    ``solved``: the bvp solver's last sweep at ``q``, whose ZMP, centres of mass and Φ are those
    numbers already (the same functions of the same q); without it they are computed here.
    ``references``: ``dae.references(t)`` if already computed."""
    model, robot = dae.model, dae.robot
    ref, zmp_ref = dae.references(t) if references is None else references
    h = float(t[1] - t[0])
    v, a = finite_difference_velocity(model, q, h)
    bodies = BodySet.of(model)
    gait = dae.gait
    plane = None if gait.flat else gait.zmp_plane(t).pos[:, 0]
    if solved is None:
        H, _ = BatchKinematics(model)(q, jacobians=False)
        Hb = H[:, list(bodies.joint_ids)]
        p, R = Hb[..., :3, 3], Hb[..., :3, :3]
        zmp, centres = discrete_zmp(bodies, p, R, h, plane), bodies.centres(p, R)
        phi = dae.constraints.evaluate(q, H, ref.pos, t=t)[0]
    else:
        zmp, centres, phi = solved.zmp, solved.c, solved.phi
    # The same motion's ZMP by Pinocchio's centroidal dynamics (continuous form, at the samples'
    # finite-difference q̇, q̈): agrees with the sampled-motion ZMP to O(h^2).
    zmp_centroidal = np.array([dae.multibody_zmp(q[k], v[k], a[k], 0.0 if plane is None else plane[k])
                               for k in range(t.size)])
    n = len(robot.root.horizontal)  # the ZMP's components
    solver_meta["max_zmp_error_centroidal_m"] = float(np.max(np.abs(zmp_centroidal[:, :n] - zmp_ref.pos[:, :n])))
    com = np.einsum("i,kij->kj", bodies.mass, centres) / bodies.mass.sum()
    residual = np.max(np.abs(phi), axis=1)
    contact = np.column_stack([dae.gait.in_contact(s, t) for s in ("left", "right")])
    meta = {
        "walk": dae.gait.walk.record(),
        "robot": {**robot.identity(), "mass_kg": dae.mass, "planar": robot.planar, "source": robot.source},
        "solver": solver_meta,
        # [rad] joint -> how far the plan goes beyond the URDF's position limits: empty on every plan
        # returned (walkgen.planner.feasibility.check_joint_limits refuses the others)
        "joints_beyond_limits": robot.joints_beyond_limits(q),
        # the feed-forward torque (inverse dynamics with the planned ground reaction) against the
        # drives' effort limits, per joint (walkgen.planner.effort)
        "feedforward_effort": effort_report(robot, feedforward_torques(
            robot, q, v, a, zmp, gait.boxes, getattr(robot.replay, "armature", 0.0))),
        "footsteps": gait.footstep_records(),
        "terrain": terrain_record(gait),
        "phases": [{"kind": p.kind, "t0": p.t0, "t1": p.t1, "stance": list(p.stance), "step": p.step}
                   for p in gait.phases],
    }
    return Plan(t=t, q=q, v=v, a=a, zmp_ref=zmp_ref.pos, zmp=zmp, com=com, contact=contact,
                coordinate_names=robot.coordinate_names, planar=robot.planar, method=method,
                constraint_residual=residual, meta=meta, zmp_plane=plane)


def terrain_record(gait: GaitReference) -> dict:
    """plan.json's ``terrain``: the floor and one box per raised tread (:mod:`walkgen.planner.terrain`)."""
    floor = floor_box(gait.footsteps, [p[:2] for p in gait.start.values()])
    return {"boxes": [floor.to_dict(), *(b.to_dict() for b in gait.boxes)],
            "zmp_plane": "horizontal, at the stance tread's height (between the two treads in double support)"}
