"""The MuJoCo check, on the paper's planar biped and on Talos (3D): planned walks replay without
falling, and physically wrong plans fall.

Every test here runs the physics; none mocks it. Plans come from the session fixtures of
``conftest.py`` (bvp planner: the default walk, Talos' 6 steps of 0.2 m) or are derived from
them: a standing plan whose base is moved with the soles held, its joints re-solved (the paper
biped's legs by inverse kinematics, Talos' by the planner's own position analysis, eqs. 15-16),
so that its ZMP (recomputed from the motion: at rest, the centre of mass) is inside or beyond
the feet; and the ivp planner's plan up to its divergence. The checks that are the same for
every robot are parametrized by robot; a robot's own checks are tests of their own.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pinocchio as pin
import pytest

from walkgen.cli import main as walkgen_main
from walkgen.errors import PlanFileError
from walkgen.geometry import GRAVITY
from walkgen.models import PAPER_BIPED, load_robot
from walkgen.planner import WalkDescription
from walkgen.planner.api import make_dae
from walkgen.planner.discrete import BodySet, discrete_zmp, sample_bodies
from walkgen.planner.effort import split_ground_reactions
from walkgen.planner.plan import PLANAR_REQUIRED, PlanTable, read_plan_csv, write_plan_table
from walkgen.validation import (
    ReplayOptions,
    print_validation_table,
    sim_columns,
    validate_plan_file,
    validate_plan_table,
)
from walkgen.validation.reference import build_reference, split_ground_reaction
from walkgen.validation.robots import replay_robot, replay_robot_for

#: robot -> the session fixture (conftest.py) of its default plan
PLANS = {"paper_biped": "default_plan", "talos": "talos_plan"}
ROBOT_NAMES = sorted(PLANS)


# ---------------------------------------------------------------------- helpers
def leg_ik(base: np.ndarray, sole_xz: np.ndarray, desc=PAPER_BIPED) -> np.ndarray:
    """(hip, knee, ankle) [rad] putting the sole centre at ``sole_xz`` (T, 2), sole flat, for base (T, 3)."""
    x, z, pitch = base.T
    hip_x = x - desc.hip_below_base * np.sin(pitch)
    hip_z = z - desc.hip_below_base * np.cos(pitch)
    dx, dz = sole_xz[:, 0] - hip_x, sole_xz[:, 1] + desc.foot.length - hip_z
    l1, l2 = desc.thigh.length, desc.shank.length
    reach = np.hypot(dx, dz)
    assert np.all(reach < l1 + l2), "test plan out of the legs' reach"
    thigh = np.arctan2(-dx, -dz) - np.arccos((l1**2 + reach**2 - l2**2) / (2 * l1 * reach))
    knee = np.pi - np.arccos((l1**2 + l2**2 - reach**2) / (2 * l1 * l2))
    hip = thigh - pitch
    return np.column_stack([hip, knee, -(pitch + hip + knee)])


def soles(q: np.ndarray) -> np.ndarray:
    """Sole centres (T, 2, 3) of configurations q by Pinocchio forward kinematics."""
    model = load_robot().model
    data = model.createData()
    ids = [model.getFrameId(f"{s}_sole") for s in ("left", "right")]
    out = np.zeros((len(q), 2, 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        out[k] = [data.oMf[i].translation for i in ids]
    return out


def standing(table: PlanTable, duration: float) -> PlanTable:
    """The first sample of ``table`` held for ``duration`` [s]: a plan of standing still."""
    n = int(round(duration / table.dt)) + 1
    cols = {k: np.full(n, v[0], dtype=float) for k, v in table.columns.items()}
    cols["t"] = np.arange(n) * table.dt
    return PlanTable(f"{table.path} (standing)", cols, table.coordinate_names, meta=table.meta)


def moved_hip(table: PlanTable, shift: float) -> PlanTable:
    """``table`` with the hip ``shift`` [m] forward, legs re-solved, ZMP recomputed from the motion."""
    cols = {k: np.array(v, dtype=float) for k, v in table.columns.items()}
    q = np.column_stack([cols[n] for n in table.coordinate_names])
    feet = soles(q)
    cols["base_x"] = cols["base_x"] + shift
    base = np.column_stack([cols["base_x"], cols["base_z"], cols["base_pitch"]])
    for s, p in enumerate(("l", "r")):
        angles = leg_ik(base, feet[:, s, [0, 2]])
        for i, joint in enumerate(("hip", "knee", "ankle")):
            cols[f"{p}_{joint}"] = angles[:, i]
    moved = PlanTable(f"{table.path} (hip +{shift} m)", cols, table.coordinate_names, meta=table.meta)
    model = load_robot().model
    cols["zmp_x"] = discrete_zmp(BodySet.of(model), *sample_bodies(model, moved.q()), moved.dt)[:, 0]
    return moved


def standing_shifted(table: PlanTable, shift, duration: float = 1.5) -> PlanTable:
    """The first sample of ``table`` with the base moved by ``shift`` = (dx, dy) [m], joint
    angles re-solved by position analysis, held still for ``duration`` [s]; ZMP recomputed."""
    robot = load_robot("talos")
    dae = make_dae(WalkDescription.for_robot("talos"), robot)
    names = robot.coordinate_names
    q0 = np.array([table.columns[n][0] for n in names])
    dae.constraints.at(q0)
    chi = dae.constraints.independent() + np.asarray(shift, dtype=float)
    ref = dae.constraints.references(np.array([0.0]))
    q = dae.position_analysis(chi, ref.pos[0], q0, 0.0)
    n = int(round(duration / table.dt)) + 1
    cols = {k: np.full(n, v[0], dtype=float) for k, v in table.columns.items()}
    cols["t"] = np.arange(n) * table.dt
    for i, name in enumerate(names):
        cols[name] = np.full(n, q[i])
    zmp = discrete_zmp(BodySet.of(robot.model), *sample_bodies(robot.model, np.tile(q, (3, 1))), table.dt)[1]
    cols["zmp_x"], cols["zmp_y"] = np.full(n, zmp[0]), np.full(n, zmp[1])
    return PlanTable(f"{table.path} (standing, base moved {tuple(shift)} m)", cols, table.coordinate_names,
                     meta={"robot": table.meta["robot"]})


@pytest.fixture(scope="module")
def default_table(default_plan):
    return read_plan_csv(default_plan[1], PLANAR_REQUIRED)


@pytest.fixture(scope="module")
def talos_table(talos_plan):
    return read_plan_csv(talos_plan[1])


@pytest.fixture(params=ROBOT_NAMES)
def walk(request):
    """(robot name, its default Plan, plan.csv, the replay of it) for each robot."""
    name = request.param
    plan, csv_path = request.getfixturevalue(PLANS[name])
    result = request.getfixturevalue("default_result" if name == "paper_biped" else "talos_result")
    return name, plan, csv_path, result


# ---------------------------------------------------------------------- the walks
#: robot -> the CoP's RMS distance to the planned ZMP [m] its default walk stays under, per axis
COP_RMS = {"paper_biped": {"cop_rms_error_m": 0.02}, "talos": {"cop_x_rms_error_m": 0.03, "cop_y_rms_error_m": 0.03}}


def test_default_walk_replays_without_falling(walk):
    name, plan, _, r = walk
    assert r.walked, r.verdict
    assert r.plan["robot"] == name
    m = r.metrics
    for key, bound in COP_RMS[name].items():
        assert m[key] < bound, key
    assert m["final_base_error_m"] < 0.05
    assert m["distance_walked_m"] == pytest.approx(plan.q[-1, 0] - plan.q[0, 0], abs=0.05)
    assert m["stance_slip_max_m"] < 0.01
    assert r.followed_plan and r.tracking_issue is None


def test_talos_walk_sways_its_cop_between_the_feet_within_its_torque_limits(talos_plan, talos_result):
    plan, _ = talos_plan
    r = talos_result
    assert plan.meta["walk"]["steps"] >= 6 and plan.meta["walk"]["step_length"] == pytest.approx(0.2)
    m = r.metrics
    assert m["joints_over_effort_limit"] == []  # the plan is within the URDF's torque limits
    assert m["real_time_factor_x"] > 0  # measured and recorded; its speed is scripts/bench_talos.py's to judge
    # The CoP moves laterally between the feet as planned: over 0.15 m from one foot to the other.
    cop_y = r.sim.cop[:r.sim.walk_samples, 1]
    assert np.nanmax(cop_y) - np.nanmin(cop_y) > 0.15


def test_the_stabilizer_keeps_the_default_walk_walked_and_followed(default_plan, default_result, tmp_path):
    """``walkgen validate --stabilizer``: walked, followed, the CoP no further from the plan's ZMP
    than open loop by more than 1 mm RMS, with the robot's own gains (the paper biped adjusts no
    step) and a gain given on the command line over them."""
    assert walkgen_main(["validate", str(default_plan[1]), "-o", str(tmp_path), "-q", "--stabilizer",
                         "--stabilizer-gain", "dcm=2.5"]) == 0
    closed = json.loads((tmp_path / "validation.json").read_text())
    assert closed["walked"] and closed["followed_plan"], closed.get("tracking_issue")
    assert closed["metrics"]["cop_rms_error_m"] < default_result.metrics["cop_rms_error_m"] + 1e-3
    gains = closed["options"]["stabilizer"]
    assert gains["step_adjustment"] == 0.0 and gains["dcm"] == 2.5
    assert closed["metrics"]["stabilizer_max_step_adjustment_m"] == 0.0
    assert 0 < closed["metrics"]["stabilizer_max_dcm_error_m"] < 0.01  # it measured a small error
    assert walkgen_main(["validate", str(default_plan[1]), "-o", str(tmp_path / "bad"), "-q",
                         "--stabilizer-gain", "dcm"]) == 2


def test_the_stabilizer_keeps_talos_walked_and_followed_adjusting_its_steps(talos_plan, talos_result, tmp_path):
    """``walkgen validate --stabilizer`` on Talos (step adjustment included): walked, followed, and
    the CoP no further from the plan's ZMP than open loop by more than 1 mm RMS."""
    assert walkgen_main(["validate", str(talos_plan[1]), "-o", str(tmp_path / "ok"), "-q", "--stabilizer"]) == 0
    closed = json.loads((tmp_path / "ok" / "validation.json").read_text())
    assert closed["walked"] and closed["followed_plan"], closed.get("tracking_issue")
    assert closed["metrics"]["cop_rms_error_m"] < talos_result.metrics["cop_rms_error_m"] + 1e-3
    assert closed["options"]["stabilizer"]["step_adjustment"] > 0


def test_staying_up_is_not_walking_the_plan(default_plan):
    """PD alone, ten times stiffer, does not fall, but its feet tip and slide: the CoP is a
    decimetre off the plan. The verdict says so (the exit code stays "did not fall")."""
    [kp] = {g.kp for g in load_robot().replay.groups}  # the robot file's, one for every leg joint
    r = validate_plan_file(default_plan[1], ReplayOptions(feedforward=False, kp=10 * kp))
    assert r.walked
    assert not r.followed_plan
    assert "CoP" in r.tracking_issue and "off the plan" in r.verdict
    assert r.metrics["cop_rms_error_m"] > 0.05


def test_ten_step_walk_replays_without_falling(ten_step_plan):
    r = validate_plan_file(ten_step_plan[1])
    assert r.walked, r.verdict
    assert r.metrics["cop_rms_error_m"] < 0.02
    assert r.metrics["final_base_error_m"] < 0.05


def test_a_plan_sampled_at_10_ms_replays(default_table):
    """Every other sample of the 5 ms plan: a 10 ms plan, recorded at its own sample times."""
    cols = {k: v[::2] for k, v in default_table.columns.items()}
    r = validate_plan_table(PlanTable("10 ms", cols, default_table.coordinate_names, meta=default_table.meta))
    assert r.walked, r.verdict
    assert r.sim.substeps == 10
    np.testing.assert_allclose(r.sim.t[:cols["t"].size], cols["t"], atol=1e-12)
    assert r.metrics["final_base_error_m"] < 0.05


def test_pd_alone_at_the_default_gains_falls(default_plan):
    """The feed-forward is what makes the walk: without it the same servo lets the robot fall."""
    r = validate_plan_file(default_plan[1], ReplayOptions(feedforward=False))
    assert not r.walked
    assert r.fall_reason == "trunk_pitched_over"


# ---------------------------------------------------------------------- the validator can fail
def test_standing_with_the_zmp_beyond_the_toes_falls_forward(default_table):
    """Hip 0.25 m ahead while standing: the ZMP (= centre of mass at rest) is beyond the toes."""
    lean = moved_hip(standing(default_table, 1.0), 0.25)
    toes = PAPER_BIPED.sole_length / 2
    assert np.min(lean.columns["zmp_x"]) > toes + 0.02
    r = validate_plan_table(lean)
    assert not r.walked
    assert r.fall_reason == "trunk_pitched_over"
    assert r.fall_time < 1.0
    assert r.sim.q[-1, 2] > 0.5  # pitched forward (positive pitch leans the trunk forward)


@pytest.mark.parametrize("shift, options, reason", [
    (0.30, {}, "trunk_too_low"),  # so far ahead that the knees give way first
    (0.25, {"fall_pitch": 3.0, "fall_drop": 1.0}, "link_touched_ground"),  # other checks off: it lands
])
def test_each_fall_reason_is_reported(default_table, shift, options, reason):
    r = validate_plan_table(moved_hip(standing(default_table, 1.0), shift), ReplayOptions(**options))
    assert not r.walked
    assert r.fall_reason == reason, r.verdict


#: robot -> (a standing lean that keeps the ZMP inside the feet, the smallest CoM offset from the
#: feet's centre it gives per horizontal axis [m], the CoP's RMS error bound [m]): the paper biped's
#: hip 0.10 m forward (the ZMP 5 cm inside the toes); Talos' base 4 cm forward and 3 cm left (the
#: PD gives a little under the lean: ~2 mm).
INSIDE_LEANS = {"paper_biped": (lambda table: moved_hip(standing(table, 1.0), 0.10), (0.04,), 2e-3),
                "talos": (lambda table: standing_shifted(table, (0.04, 0.03), duration=1.0), (0.02, 0.015), 5e-3)}


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_standing_with_the_zmp_inside_the_feet_stands(request, name):
    """A lean that keeps the ZMP inside the support polygon: the robot stands, and the measured
    centre of pressure is the centre of mass (static balance), within 1 mm, carrying the weight."""
    plan_csv = request.getfixturevalue(PLANS[name])[1]
    lean, away, cop_rms = INSIDE_LEANS[name]
    r = validate_plan_table(lean(read_plan_csv(plan_csv)), ReplayOptions(settle=0.5))
    assert r.walked, r.verdict
    robot = load_robot(name)
    com = pin.centerOfMass(robot.model, robot.model.createData(), r.sim.q[-1])
    axes = len(robot.root.horizontal)
    assert np.all(com[:axes] > away)  # away from the feet's centre: the test sees sign and weighting
    np.testing.assert_allclose(r.sim.cop[-1, :axes], com[:axes], atol=1e-3)
    weight = robot.total_mass * GRAVITY
    assert r.sim.fz_left[-1] + r.sim.fz_right[-1] == pytest.approx(weight, rel=2e-3)
    assert r.metrics["cop_rms_error_m"] < cop_rms


# Falling sideways about the sole's edge, the base drops 0.15 m at a roll of ~0.55 rad, so the
# height and roll thresholds (0.15 m, 0.5 rad) trip within a few ms of each other: either is the
# right verdict, and the direction of the fall is checked below.
@pytest.mark.parametrize("shift, reasons, axis, sign", [
    ((0.15, 0.0), ("trunk_pitched_over",), 0, +1),  # CoM 2 cm beyond the toes: falls forward
    ((0.0, 0.20), ("trunk_rolled_over", "trunk_too_low"), 1, +1),  # CoM beyond the left sole's outer edge
])
def test_talos_standing_with_the_zmp_outside_the_feet_falls(talos_table, shift, reasons, axis, sign):
    lean = standing_shifted(talos_table, shift)
    robot = load_robot("talos")
    edge = (robot.sole_length / 2, robot.foot_lateral["left"] + robot.sole_width / 2)[axis]
    assert sign * lean.columns[("zmp_x", "zmp_y")[axis]][0] > edge + 0.01
    r = validate_plan_table(lean)
    assert not r.walked
    assert r.fall_reason in reasons, r.verdict
    assert r.fall_time < 1.5
    # It fell that way: the trunk's z axis leans towards +x (forward) or +y (left).
    quat = r.sim.q[-1, 3:7]
    up = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix()[:, 2]
    assert sign * up[axis] > 0.4


@pytest.mark.xdist_group("ivp")
def test_the_ivp_plan_up_to_its_divergence_falls(tmp_path, ivp_divergence):
    partial = ivp_divergence.partial
    csv_path = partial.write(tmp_path).csv
    r = validate_plan_file(csv_path)
    assert not r.walked
    # The cut plan ends with the hip running backwards off the feet: the trunk goes down. Which
    # of its two thresholds (height, pitch) trips first depends on the swing profile's details.
    assert r.fall_reason in ("trunk_too_low", "trunk_pitched_over")
    assert r.fall_time > partial.t[-1] - 0.5


# ---------------------------------------------------------------------- the feed-forward
def test_planned_ground_reaction_has_its_centre_of_pressure_at_the_zmp():
    sole = np.array([[0.0, 0.0, 0.0], [0.36, 0.0, 0.0]])
    for zmp in (0.0, 0.1, 0.36, 0.5, -0.05):
        share, pts = split_ground_reaction(zmp, sole, np.array([True, True]))
        assert share.sum() == pytest.approx(1.0) and np.all(share >= 0)
        assert share @ np.array([p[0] for p in pts]) == pytest.approx(zmp, abs=1e-12)
    share, pts = split_ground_reaction(0.3, sole, np.array([False, True]))
    np.testing.assert_allclose(share, [0.0, 1.0])
    assert pts[1][0] == pytest.approx(0.3)


def test_planned_ground_reaction_has_its_centre_of_pressure_at_the_zmp_in_x_and_y():
    sole = np.array([[0.0, 0.085, 0.0], [0.2, -0.085, 0.0]])
    down = np.array([True, True])
    for zmp in ([0.0, 0.085], [0.1, 0.0], [0.2, -0.085], [0.05, 0.03], [0.3, 0.1], [-0.02, -0.1]):
        share, pts = split_ground_reaction(np.array(zmp), sole, down)
        assert share.sum() == pytest.approx(1.0) and np.all(share >= 0)
        np.testing.assert_allclose(share @ np.array([p[:2] for p in pts]), zmp, atol=1e-12)
        np.testing.assert_allclose([p[2] for p in pts], 0.0)
    share, _ = split_ground_reaction(np.array([0.1, 0.0]), sole, down)
    np.testing.assert_allclose(share, [0.5, 0.5])  # halfway between the feet: half each
    share, pts = split_ground_reaction(np.array([0.21, -0.08]), sole, np.array([False, True]))
    np.testing.assert_allclose(share, [0.0, 1.0])
    np.testing.assert_allclose(pts[1][:2], [0.21, -0.08])



def test_the_ground_reaction_of_many_samples_is_each_samples():
    """Samples with both soles down (the centres apart and on top of each other), one down (either)
    and none, in one call: row by row what each alone gives, the left foot's share in [0, 1]."""
    sole = np.array([[[0.0, 0.085, 0.0], [0.2, -0.085, 0.0]]] * 3 + [[[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]]]
                    + [[[0.0, 0.085, 0.02], [0.3, -0.085, 0.0]]] * 3)
    down = np.array([[True, True]] * 4 + [[True, False], [False, True], [False, False]])
    zmp = np.array([[0.05, 0.03], [0.5, 0.2], [-0.1, 0.0], [0.1, 0.0], [0.02, 0.08], [0.29, -0.08], [0.1, 0.0]])
    share, points = split_ground_reactions(zmp, sole, down)
    for k in range(len(zmp)):
        one_share, one_points = split_ground_reaction(zmp[k], sole[k], down[k])
        np.testing.assert_array_equal(share[k], one_share)
        np.testing.assert_array_equal(points[k], np.array(one_points))
    np.testing.assert_array_equal(share[1:4, 0], [0.0, 1.0, 0.5])  # clipped ahead, behind; coinciding: half
    np.testing.assert_array_equal(share[4:], [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(points[4, 0, :2], zmp[4])
    np.testing.assert_array_equal(points[6], sole[6])  # none down: nothing moved

#: robot -> (the session fixture of its default plan, atol of tau_ff [N m], bound of Pinocchio's
#: root rows after the ground wrench [N, N m]: a planar root's force rows vanish by construction,
#: its pitch row and a free flyer's moment rows to what the plan's ZMP error leaves)
REFERENCE_ROBOTS = {"paper_biped": ("default_plan", 1e-8, 0.5), "talos": ("talos_plan", 1e-7, 0.1)}


@pytest.fixture(scope="module", params=sorted(REFERENCE_ROBOTS))
def reference_of(request):
    """(robot name, its plan, replay robot, MuJoCo model, reference) of each robot's default walk."""
    name = request.param
    plan, csv_path = request.getfixturevalue(REFERENCE_ROBOTS[name][0])
    table = read_plan_csv(csv_path)
    rr = replay_robot_for(table)
    opts = ReplayOptions(robot=name).resolved()
    model = rr.load_model(opts.contact, 0.001, opts.armature)
    return name, plan, rr, model, build_reference(table, rr, model, 1e-5)


def test_feedforward_equals_pinocchio_rnea_minus_ground_wrench(reference_of):
    """tau_ff = S (rnea(q, v, a) + armature a - sum J_i^T F_i - J_rot,i^T M_z,i e_z), with Pinocchio's
    RNEA and frame Jacobians, for a planar and a free-flyer root alike."""
    name, _, rr, m, ref = reference_of
    _, atol, root_bound = REFERENCE_ROBOTS[name]
    model, data, robot = rr.model, rr.model.createData(), rr.robot
    armature = np.zeros(model.nv)
    for joint in rr.actuated:
        armature[model.joints[model.getJointId(joint)].idx_v] = m.dof_armature[m.joint(joint).dofadr[0]]
    feet = {s: model.frames[robot.frame_id(robot.sole_frames[s])].parentJoint for s in ("left", "right")}
    n_root = robot.root.nv
    for k in range(0, ref.t.size, 97):
        tau = pin.rnea(model, data, ref.q[k], ref.v[k], ref.a[k]).copy() + armature * ref.a[k]
        pin.computeJointJacobians(model, data, ref.q[k])
        for i, side in enumerate(("left", "right")):
            if not ref.grf[k, i].any():
                continue
            j = feet[side]
            J6 = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)
            lever = ref.grf_point[k, i] - data.oMi[j].translation
            Jp = J6[:3] - pin.skew(lever) @ J6[3:]  # the point on the foot where the force acts
            tau -= Jp.T @ ref.grf[k, i] + J6[5] * ref.free_moment[k, i]
        np.testing.assert_allclose(ref.tau_ff[k], tau[n_root:], atol=atol)
        assert np.max(np.abs(tau[:n_root])) < root_bound
    if robot.planar:  # its root rows are world F_x, F_z: balanced exactly by construction
        assert np.max(np.abs(ref.base_residual[:, :2])) < 1e-9


def test_contact_phases_come_from_the_sole_heights(reference_of):
    """Wherever the planner's own flags say "down", the sole heights say so too; they differ only
    where a swinging sole is within 10 um of the floor (just after lift-off, before touch-down)."""
    _, plan, _, _, ref = reference_of
    assert not np.any(plan.contact & ~ref.contact)
    assert np.mean(ref.contact == plan.contact) > 0.95


@pytest.mark.parametrize("reference_of", ["talos"], indirect=True)
def test_feedforward_base_rows_vanish_for_the_planned_motion(reference_of):
    """A free flyer's planned ground wrench balances the contact-free inverse dynamics: the force
    and yaw rows by construction, the roll and pitch rows because the plan's ZMP is its motion's
    (to 0.1 mm)."""
    name, _, _, _, ref = reference_of
    weight = load_robot(name).total_mass * GRAVITY
    assert np.max(np.abs(ref.base_residual[:, :3])) < 1e-6  # N
    assert np.max(np.abs(ref.base_residual[:, 5])) < 1e-6  # N m, yaw
    assert np.max(np.abs(ref.base_residual[:, 3:5])) / weight < 1e-4  # m: the ZMP discrepancy
    # The total planned force is the weight plus the centroidal momentum rate: about m g vertically.
    fz = ref.grf[:, :, 2].sum(axis=1)
    assert np.all(np.abs(fz / weight - 1.0) < 0.2)


# ---------------------------------------------------------------------- outputs and the command line
def test_write_gives_validation_json_and_sim_csv(walk, tmp_path, capsys):
    name, plan, _, result = walk
    path = result.write(tmp_path)
    assert path == tmp_path / "validation.json"
    doc = json.loads(path.read_text())
    assert doc["walked"] is True and doc["fall"] is None and doc["plan"]["robot"] == name
    assert doc["metrics"]["cop_rms_error_m"] == pytest.approx(result.metrics["cop_rms_error_m"])
    rr = replay_robot(name)
    assert set(doc["options"]["gains"]) == set(rr.actuated)
    with open(tmp_path / "sim.csv") as fh:
        rows = list(csv.reader(fh))
    header = tuple(rows[0])
    assert header == sim_columns(rr.coordinate_names, rr.actuated)
    assert header[1:1 + len(rr.coordinate_names)] == load_robot(name).coordinate_names
    assert {f"cop_{a}" for a in rr.root.horizontal} | {"fz_left", "fz_right"} <= set(header)
    assert len(rows) - 1 == result.sim.t.size
    np.testing.assert_allclose([float(r[0]) for r in rows[1:plan.t.size + 1]], plan.t, atol=1e-9)
    print_validation_table(result)
    assert "CoP - planned ZMP" in capsys.readouterr().out


def test_talos_sim_csv_has_every_joints_torque_and_the_table_the_y_error(talos_result, tmp_path, capsys):
    talos_result.write(tmp_path)
    with open(tmp_path / "sim.csv") as fh:
        header = next(csv.reader(fh))
    assert header[1:40] == list(load_robot("talos").coordinate_names)
    assert {"cop_x", "cop_y", "tau_leg_left_4_joint", "tau_arm_right_2_joint"} <= set(header)
    print_validation_table(talos_result)
    assert "CoP - planned ZMP y" in capsys.readouterr().out


def test_cli_exit_codes(default_plan, default_table, tmp_path, capsys):
    assert walkgen_main(["validate", str(default_plan[1]), "-o", str(tmp_path / "ok"), "-q"]) == 0
    assert (tmp_path / "ok" / "validation.json").is_file() and (tmp_path / "ok" / "sim.csv").is_file()

    lean = tmp_path / "lean.csv"
    write_plan_table(moved_hip(standing(default_table, 1.0), 0.25), lean)
    assert walkgen_main(["validate", str(lean), "-q", "--robot", "paper_biped"]) == 1
    assert json.loads((tmp_path / "validation.json").read_text())["fall"]["reason"] == "trunk_pitched_over"

    capsys.readouterr()
    assert walkgen_main(["validate", str(tmp_path / "nope.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err

    cols = {k: v for k, v in default_table.columns.items() if k != "zmp_x"}
    write_plan_table(PlanTable("x", cols, default_table.coordinate_names), tmp_path / "nozmp.csv")
    assert walkgen_main(["validate", str(tmp_path / "nozmp.csv"), "--robot", "paper_biped"]) == 2
    assert "zmp_x" in capsys.readouterr().err

    cols = dict(default_table.columns)
    cols["t"] = cols["t"].copy()
    cols["t"][100] += 0.002
    write_plan_table(PlanTable("x", cols, default_table.coordinate_names), tmp_path / "jitter.csv")
    assert walkgen_main(["validate", str(tmp_path / "jitter.csv"), "--robot", "paper_biped"]) == 2
    assert "uniformly" in capsys.readouterr().err


def test_a_table_without_the_zmp_is_refused(default_table):
    cols = {k: v for k, v in default_table.columns.items() if k != "zmp_x"}
    with pytest.raises(PlanFileError, match="zmp_x"):
        validate_plan_table(PlanTable("x", cols, default_table.coordinate_names, meta=default_table.meta))


def test_talos_cli_exit_codes(talos_table, tmp_path, capsys):
    lean = tmp_path / "lean.csv"
    write_plan_table(standing_shifted(talos_table, (0.0, 0.20)), lean)
    capsys.readouterr()
    assert walkgen_main(["validate", str(lean), "-q"]) == 2  # a CSV alone names no robot
    assert "does not say which robot" in capsys.readouterr().err
    assert walkgen_main(["validate", str(lean), "-q", "--robot", "talos"]) == 1
    assert json.loads((tmp_path / "validation.json").read_text())["fall"]["reason"] in ("trunk_rolled_over",
                                                                                       "trunk_too_low")

    cols = {k: v for k, v in talos_table.columns.items() if k != "zmp_y"}
    write_plan_table(PlanTable("x", cols, talos_table.coordinate_names), tmp_path / "nozmp.csv")
    capsys.readouterr()
    assert walkgen_main(["validate", str(tmp_path / "nozmp.csv"), "--robot", "talos"]) == 2
    assert "zmp_y" in capsys.readouterr().err


def test_a_plan_of_another_robot_is_refused(talos_table):
    with pytest.raises(PlanFileError, match="missing columns base_pitch, l_hip.* of robot 'paper_biped'"):
        validate_plan_table(talos_table, ReplayOptions(robot="paper_biped"))
    with pytest.raises(PlanFileError, match="of robot 'g1'"):
        validate_plan_table(talos_table, ReplayOptions(robot="g1"))
    cols = {k: v for k, v in talos_table.columns.items() if k != "leg_left_4_joint"}
    with pytest.raises(PlanFileError, match="leg_left_4_joint"):
        validate_plan_table(PlanTable("x", cols, talos_table.coordinate_names, meta=talos_table.meta))


def test_a_table_that_names_no_robot_is_refused(talos_table):
    """Nothing is guessed from the columns: a table without plan.json and without a robot is bad input."""
    with pytest.raises(PlanFileError, match="does not say which robot.*--robot"):
        validate_plan_table(PlanTable("x", dict(talos_table.columns), talos_table.coordinate_names))


def test_cop_window_is_at_least_5_ms_whatever_the_sample_period():
    """A CoP sample averages the simulation steps around its time: one sample period at 5 ms
    and coarser (each step counted once, as before), but never fewer than 5 ms of steps: at a 2 ms
    sample period MuJoCo's contact chatter got through a 2-step window (CoP error 10.7 mm RMS
    against 6.6 mm with the 5 ms window, on the same replay)."""
    from walkgen.validation.options import ReplayOptions
    from walkgen.validation.replay import cop_windows

    dt = ReplayOptions().timestep
    width = lambda substeps: max(substeps, int(round(ReplayOptions().cop_window / dt)))  # noqa: E731
    # 5 ms plan, 1 ms steps: windows tile the steps, each step in exactly one window.
    lo, hi = cop_windows(6, 5, width(5), 26)
    assert (lo.tolist(), hi.tolist()) == ([0, 3, 8, 13, 18, 23], [3, 8, 13, 18, 23, 26])
    # 10 ms plan: the sample period (10 steps) is the wider.
    lo, hi = cop_windows(3, 10, width(10), 21)
    assert (hi - lo).tolist() == [5, 10, 6]
    # 2 ms plan: 5 steps around each sample, overlapping.
    lo, hi = cop_windows(5, 2, width(2), 9)
    assert (lo.tolist(), hi.tolist()) == ([0, 0, 2, 4, 6], [3, 5, 7, 9, 9])


@pytest.mark.parametrize("period, samples, followed", [(0.005, 4, True), (0.005, 5, False), (0.0075, 3, True),
                                                       (0.0075, 4, False), (0.01, 2, True), (0.01, 3, False)])
def test_the_early_touchdown_limit_is_counted_in_the_plan_s_samples(period, samples, followed):
    """A swing foot loaded before its touchdown is measured in the plan's samples, so the 20 ms limit
    is taken in whole samples: at 7.5 ms, 3 of them (22.5 ms) follow the plan (the same walk spline-
    resampled to 7.5 ms was judged off the plan, at 0.5-20 ms it walked)."""
    from walkgen.validation.result import ValidationResult

    metrics = {"final_base_error_m": 0.0, "cop_rms_error_m": 0.0,
               "touchdowns": [{"foot": "left", "loaded_before_s": samples * period, "peak_load_x": 0.3,
                               "planned_s": 2.0}]}
    r = ValidationResult(walked=True, fall_time=None, fall_reason=None, fall_message=None, metrics=metrics,
                         sim=None, options={}, plan={"planar": True, "sample_period_s": period})
    assert r.followed_plan is followed, r.tracking_issue


def test_a_plan_beyond_its_robots_joint_limits_is_never_a_success(default_plan, tmp_path):
    """A plan made elsewhere with one sample's knee 0.3 rad off (60 rad/s by finite differences,
    against the paper biped's 30 rad/s): the replay says so first, records it, and the verdict is not
    "walked" whatever the robot did (validate did not check a plan it did not make)."""
    import walkgen

    lines = default_plan[1].read_text().splitlines()
    header = lines[0].split(",")
    k = header.index("l_knee")
    cells = lines[51].split(",")
    cells[k] = repr(float(cells[k]) + 0.3)
    (tmp_path / "plan.csv").write_text("\n".join([*lines[:51], ",".join(cells), *lines[52:]]) + "\n")
    said = []
    r = walkgen.validate(tmp_path / "plan.csv", robot="paper_biped", progress=said.append)
    beyond = r.metrics["plan_beyond_joint_limits"]
    assert beyond.startswith("the plan takes joint 'l_knee' beyond its limit by") and "rad/s" in beyond
    assert any(line == f"warning: {beyond}" for line in said)
    assert not r.followed_plan and (not r.walked or beyond in r.verdict)
    assert walkgen.validate(default_plan[1]).metrics["plan_beyond_joint_limits"] is None


def test_a_plan_that_puts_a_sole_into_the_ground_is_never_a_success(default_plan, default_result, tmp_path):
    """A plan made elsewhere whose base sinks 20 mm from mid-walk, the joints as they were (its soles
    20 mm into the floor): MuJoCo's floor holds the feet up and the robot rides higher than planned,
    within the base limit. The replay says so first, records it, and the verdict is not "walked"
    (validate did not check a plan it did not make; it said "walked")."""
    from dataclasses import replace

    import walkgen
    from walkgen.planner.plan import read_plan_csv, write_plan_table

    table = read_plan_csv(default_plan[1])
    ramp = np.clip((table.t - 2.0) / 0.5, 0.0, 1.0)  # down 20 mm over 0.5 s from t = 2 s, then held
    write_plan_table(replace(table, columns={**table.columns, "base_z": table.columns["base_z"] - 0.02 * ramp}),
                     tmp_path / "plan.csv")
    said = []
    r = walkgen.validate(tmp_path / "plan.csv", robot="paper_biped", progress=said.append)
    sunk = r.metrics["plan_soles_in_ground"]
    assert sunk.startswith("the plan puts the ") and " 20.0 mm into the ground" in sunk, sunk
    assert any(line == f"warning: {sunk}" for line in said)
    assert not r.followed_plan and (not r.walked or sunk in r.verdict)
    assert default_result.metrics["plan_soles_in_ground"] is None


def test_a_sole_a_rounding_below_the_ground_is_not_a_plan_into_it():
    """MuJoCo's soft contact takes a sole a millimetre into the floor: within SOLE_IN_GROUND_TOL a plan is
    not flagged, past it it is; on a tread, the depth is from the tread's top."""
    from types import SimpleNamespace

    from walkgen.models.terrain import Box
    from walkgen.validation.api import SOLE_IN_GROUND_TOL, plan_soles_in_ground

    t = np.arange(0.0, 1.0, 0.005)
    tread = Box(center=(1.0, 0.0, 0.05), half_size=(0.2, 0.5, 0.05), name="step")  # its top at 0.1 m
    for x, top in ((0.0, 0.0), (1.0, 0.1)):
        for below, flagged in ((0.5 * SOLE_IN_GROUND_TOL, False), (2 * SOLE_IN_GROUND_TOL, True)):
            sole = np.zeros((t.size, 2, 3))
            sole[:, :, 0], sole[:, 0, 2], sole[:, 1, 2] = x, top, top + 0.05
            sole[50:60, 0, 2] = top - below
            ref = SimpleNamespace(t=t, dt=0.005, sole=sole, terrain=(tread,))
            said = plan_soles_in_ground(ref)
            assert (said is not None) is flagged, (x, below)
            if flagged:
                assert f"left sole {below * 1e3:.1f} mm into the ground at t = 0.250 s" in said, said


def test_a_plan_whose_zmp_columns_are_not_its_motions_is_warned_about(default_plan, default_result):
    """The replay judges the CoP against the plan's ZMP columns; a plan made elsewhere whose columns are
    not the ZMP of its own motion (zmp_x shifted 10 cm), or whose desired ZMP is not its planned one
    (zmp_ref_x shifted), is warned about with by how much (it was judged against them in silence).
    walkgen's own plans: the recomputed ZMP is the column's."""
    from dataclasses import replace

    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.api import ZMP_COLUMN_TOL, plan_zmp_check
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(default_plan[1])
    rr = replay_robot_for(table)
    own = plan_zmp_check(table, rr)
    assert own["warnings"] == [] and own["plan_zmp_column_off_motion_m"] < 1e-9
    assert default_result.metrics["plan_zmp_column_off_motion_m"] < 1e-9
    assert default_result.metrics["plan_zmp_planned_off_desired_m"] < 1e-9
    for column, says in (("zmp_x", "up to 100 mm from the ZMP of its own motion"),
                         ("zmp_ref_x", "desired ZMP (zmp_ref_*) is up to 100 mm from its planned ZMP")):
        shifted = replace(table, columns={**table.columns, column: table.columns[column] + 0.1})
        check = plan_zmp_check(shifted, rr)
        assert any(says in w for w in check["warnings"]), check
    small = replace(table, columns={**table.columns, "zmp_x": table.columns["zmp_x"] + 0.5 * ZMP_COLUMN_TOL})
    assert [w for w in plan_zmp_check(small, rr)["warnings"] if "own motion" in w] == []
    rounded = replace(table, columns={k: np.round(v, 6) for k, v in table.columns.items()})  # written with %.6f
    assert plan_zmp_check(rounded, rr)["warnings"] == []  # its rounding noise, differentiated, is no disagreement


def test_a_joint_a_rounding_past_its_limit_is_not_a_plan_beyond_it(default_plan):
    """A joint held at its limit and written with a few decimals passes it by a rounding: not flagged
    (PLAN_LIMIT_TOL); past it by more, it is."""
    from types import SimpleNamespace

    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.api import PLAN_LIMIT_TOL, plan_beyond_joint_limits
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(default_plan[1])
    rr = replay_robot_for(table)
    q = np.column_stack([table.columns[n] for n in rr.coordinate_names])
    k = list(rr.coordinate_names).index("l_knee")  # its lower limit is 0 (straight)
    for past, flagged in ((0.5 * PLAN_LIMIT_TOL, False), (2 * PLAN_LIMIT_TOL, True)):
        held = q.copy()
        held[:, k] = -past  # held there: no speed
        ref = SimpleNamespace(t=table.t, q=held, v=np.zeros_like(held))
        assert (plan_beyond_joint_limits(ref, rr) is not None) is flagged, past


def test_a_joint_trajectory_without_zmp_columns_is_judged_against_the_zmp_of_its_motion(default_table):
    """A plan made elsewhere with the motion alone (no zmp_* column): its ZMP is computed from its motion
    (eq. (2), as the planner's), the replay says so and judges the CoP against it, the same replay as
    the plan with its columns (it was refused: "missing column zmp_x"); with some columns only, the
    missing one is still named."""
    from walkgen.planner.evaluate import with_motion_zmp
    from walkgen.validation.robots import replay_robot_for

    bare = {k: v for k, v in default_table.columns.items() if not k.startswith("zmp_")}
    table = PlanTable("x", bare, default_table.coordinate_names)
    rr = replay_robot_for(table, "paper_biped")
    filled = with_motion_zmp(table, rr.robot)
    np.testing.assert_allclose(filled.columns["zmp_x"], default_table.columns["zmp_x"], atol=1e-12)
    said = []
    r = validate_plan_table(table, ReplayOptions(robot="paper_biped"), progress=said.append)
    full = validate_plan_table(default_table)
    assert r.metrics["plan_zmp_from_motion"] and not full.metrics["plan_zmp_from_motion"]
    assert any("has no ZMP columns: its ZMP is computed from its motion" in line for line in said)
    assert r.verdict == full.verdict
    assert r.metrics["cop_rms_error_m"] == pytest.approx(full.metrics["cop_rms_error_m"], abs=1e-9)


def test_a_walk_on_command_whose_change_was_not_replanned_is_not_followed():
    """A command change the loop could not replan leaves the robot walking the earlier commands: it did not
    walk the walk commanded, and the verdict says which change (it said "walked", exit 0, every change of
    a schedule refused in the loop)."""
    from walkgen.validation.result import ValidationResult

    metrics = {"final_base_error_m": 0.0, "cop_rms_error_m": 0.0}
    change = {"t_s": 1.8, "command": {"t": 0.8, "vx": 0.5, "vy": 0.0, "wz": 0.0}}
    for outcomes, followed in ((["replanned", "replanned"], True), (["replanned", "failed"], False)):
        changes = [{**change, "outcome": o, "message": None if o == "replanned" else "footstep 2 too long"}
                   for o in outcomes]
        r = ValidationResult(walked=True, fall_time=None, fall_reason=None, fall_message=None, metrics=metrics,
                             sim=None, options={}, plan={"planar": True, "sample_period_s": 0.005},
                             command_changes=changes)
        assert r.followed_plan is followed, r.tracking_issue
    assert r.tracking_issue == ("1 of 2 command changes not replanned (the one at t = 1.80 s, vx 0.5 m/s, vy 0 m/s, "
                                "wz 0 rad/s: failed, footstep 2 too long)")
