"""Walks as footstep lists (issue 9): the input, the straight walk as one generator of it, the
shipped examples planned exactly and replayed in MuJoCo on their terrain, swing clearance
checked against the tread boxes, and infeasible requests refused with exit 2 before solving."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import walkgen
from walkgen.errors import ConfigError, UnreachableStepError
from walkgen.models.registry import load_robot, robot_of_plan
from walkgen.planner import WalkDescription, plan_walk
from walkgen.planner.evaluate import evaluate
from walkgen.planner.plan import read_plan_csv
from walkgen.planner.terrain import EDGE_CLEARANCE, Box, polygon_distance

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "walks"
NAMES = sorted(p.stem for p in EXAMPLES.glob("*.toml"))


def on_example(name: str):
    """``name`` as a parameter whose test runs in the example's xdist group: each example is planned
    and replayed on one worker, once, and the six examples spread over the workers."""
    return pytest.param(name, marks=pytest.mark.xdist_group(f"example_{name}"))


def uses_example(name: str):
    """The xdist group of the tests that use example ``name`` (see :func:`on_example`)."""
    return pytest.mark.xdist_group(f"example_{name}")


EXAMPLE_PARAMS = [on_example(n) for n in NAMES]


# ---------------------------------------------------------------------- input
def _walk(text: str, **kw) -> WalkDescription:
    import tomllib

    return WalkDescription.from_mapping({**tomllib.loads(text), **kw}, source="test.toml")


def test_unknown_footstep_key_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"footstep 1: unknown key 'heading'; valid keys: foot, x, y, z, yaw"):
        _walk('[[footstep]]\nfoot = "left"\nx = 0.2\nheading = 0.1\n')


@pytest.mark.parametrize("missing", ["foot", "x"])
def test_missing_foot_or_x_names_the_footstep(missing):
    steps = {"foot": '"left"', "x": "0.2"}
    body = "\n".join(f"{k} = {v}" for k, v in steps.items() if k != missing)
    text = '[[footstep]]\nfoot = "right"\nx = 0.1\n[[footstep]]\n' + body + "\n"
    with pytest.raises(ConfigError, match=rf"footstep 2: missing key '{missing}'"):
        _walk(text)


@pytest.mark.parametrize("key", ["y", "yaw"])
def test_planar_robot_refuses_y_and_yaw(key):
    with pytest.raises(ConfigError, match=rf"footstep 1: key '{key}' is for 3D robots; robot 'paper_biped' is planar"):
        _walk(f'[[footstep]]\nfoot = "left"\nx = 0.2\n{key} = 0.1\n')


def test_straight_walk_keys_beside_footsteps_are_an_error():
    with pytest.raises(ConfigError, match=r"'steps' generates a straight walk"):
        _walk('steps = 3\n[[footstep]]\nfoot = "left"\nx = 0.2\n')


def test_footstep_timing_must_fit_the_grid():
    with pytest.raises(ConfigError, match=r"footstep 1: 'single_support' = 0.603 s is not a whole number"):
        _walk('[[footstep]]\nfoot = "left"\nx = 0.2\nsingle_support = 0.603\n')


def test_straight_walk_keys_generate_the_equivalent_footstep_list(default_plan):
    """The generator path and the explicit list of the same footsteps give the same plan."""
    plan, _ = default_plan
    w = WalkDescription()
    xs = [0.36, 0.72, 1.08, 1.08]
    explicit = WalkDescription(footsteps=tuple({"foot": f, "x": x} for f, x in zip(["left", "right"] * 2, xs)))
    assert [(f.foot, f.x) for f in w.footstep_list()] == [(f.foot, f.x) for f in explicit.footstep_list()]
    other = plan_walk(explicit)
    assert np.max(np.abs(other.q - plan.q)) <= 1e-12
    assert other.meta["footsteps"] == plan.meta["footsteps"]


def test_feet_need_not_alternate():
    """Two steps of the left foot, then the right: the ZMP stays on the right sole through the
    double support between the two left swings, and the plan is exact."""
    walk = WalkDescription(footsteps=({"foot": "left", "x": 0.15}, {"foot": "left", "x": 0.30},
                                      {"foot": "right", "x": 0.30}))
    plan = plan_walk(walk)
    assert plan.max_zmp_error() <= 1e-9
    steps = [f for f in plan.meta["footsteps"] if f["step"]]
    between = (plan.t > steps[0]["touch_down_s"]) & (plan.t < steps[1]["lift_off_s"])
    assert between.any() and np.allclose(plan.zmp_ref[between, 0], 0.0)  # the right sole, at x = 0


#: base_x of the default walk at t = 0, 1, ..., 5 s, planned before walks became footstep
#: lists (commit d6b91e4) by the reduced Newton solver of that time: the straight walk must still
#: give that plan. The full-space solver that replaced it converges to the same solution within
#: the two solvers' tolerances (1.6e-12 m apart here; joints within 5e-11 rad), hence 1e-10 m.
#: That the generator changes nothing is checked to 1e-12 m by the same solver above.
DEFAULT_BASE_X = (-0.0959525747635152, -0.0931775050282594, 0.194438769486488, 0.620250492763218,
                  0.968880831231854, 0.983572524738106)


def test_straight_walk_plan_is_unchanged(default_plan):
    plan, _ = default_plan
    k = [int(round(t / 0.005)) for t in range(6)]
    assert np.max(np.abs(plan.q[k, 0] - np.array(DEFAULT_BASE_X))) <= 1e-10
    assert "zmp_ref_z" not in plan.columns()


#: Talos's default walk (6 steps of 0.2 m) before walks became footstep lists: base x and y at
#: t = 0, 2, 4, 6, 8 s (the previous solver's; the same bound as above).
TALOS_BASE_XY = ((-0.000636637723445575, 0.00959678953180171, 0.386925648271259, 0.786348655031591,
                  0.998250487111886),
                 (-0.00223934519877119, -0.0728767195916145, -0.0603044684823859, -0.0599940658341927,
                  0.0114926932489646))


@pytest.mark.xdist_group("talos_plan")  # one worker reads the session's Talos plan
def test_talos_straight_walk_plan_is_unchanged(talos_plan):
    plan, _ = talos_plan
    k = [int(round(t / 0.005)) for t in (0, 2, 4, 6, 8)]
    assert np.max(np.abs(plan.q[k, :2].T - np.array(TALOS_BASE_XY))) <= 1e-10
    assert "zmp_ref_z" not in plan.columns()


# ---------------------------------------------------------------------- examples
class _OnFirstUse(dict):
    """name -> make(name), computed the first time a test asks for it."""

    def __init__(self, make):
        super().__init__()
        self.make = make

    def __missing__(self, name):
        self[name] = value = self.make(name)
        return value


@pytest.fixture(scope="session")
def examples(tmp_path_factory):
    """name -> (Plan, plan.csv path) of every shipped example, each planned once per session, when
    a test first needs it (a worker plans only the examples of the groups it runs)."""
    def make(name):
        plan = plan_walk(WalkDescription.from_toml(EXAMPLES / f"{name}.toml"))
        folder = tmp_path_factory.mktemp(name)
        plan.write(folder)
        return plan, folder / "plan.csv"

    return _OnFirstUse(make)


@pytest.fixture(scope="session")
def replays(examples):
    """name -> the MuJoCo replay of example ``name`` (validate_plan_file), once per session, on first use."""
    from walkgen.validation import validate_plan_file

    return _OnFirstUse(lambda name: validate_plan_file(examples[name][1]))


def test_the_examples_are_the_ones_promised():
    assert set(NAMES) >= {"planar_stairs_up", "planar_block", "talos_turn", "talos_side_steps", "talos_stairs",
                          "talos_timing", "talos_commands", "planar_stairs_down", "talos_stairs_down"}
    for name in NAMES:  # the walks on treads take the robot's own base height (the legs follow the treads)
        assert "base_height" not in WalkDescription.read_toml(EXAMPLES / f"{name}.toml")


STEP_DOWN = ('[[footstep]]\nfoot = "left"\nx = 0.35\nz = 0.08\n[[footstep]]\nfoot = "right"\nx = 0.70\nz = 0.08\n'
             '[[footstep]]\nfoot = "left"\nx = 1.05\n[[footstep]]\nfoot = "right"\nx = 1.05\n')


def test_the_base_is_lowered_ahead_of_a_step_down_and_raised_after_a_step_up():
    """The paper biped onto an 8 cm block and down off it at 0.35 m steps, default base height and
    timing. The base is 0.843 m above the lower tread whenever a leg is on it or about to land on
    it, and moves only during the swings: raised over the swing off the floor after the step up,
    lowered over the swing onto the floor, done at its touchdown (held at the block's height, the
    swing leg fell 44 mm short of the floor: refused as too long for its timing)."""
    from walkgen.planner.gait import GaitReference

    walk = _walk(STEP_DOWN)
    plan = plan_walk(walk)
    assert plan.max_zmp_error() <= 1e-9 and plan.meta["joints_beyond_limits"] == {}
    gait = GaitReference(walk, {"left": 0.0, "right": 0.0}, (0.2, 0.1))
    steps = {f["step"]: f for f in plan.meta["footsteps"] if f["step"] > 0}
    z = lambda t: float(gait.base_height(np.array([t])).pos[0, 0])  # noqa: E731
    h = walk.base_height
    assert z(steps[1]["touch_down_s"]) == pytest.approx(h)  # up on the block, the right foot still on the floor
    assert z(steps[1]["double_support_end_s"]) == pytest.approx(h)
    assert z(steps[2]["touch_down_s"]) == pytest.approx(h + 0.08)  # raised over the right foot's swing
    assert z(steps[3]["lift_off_s"]) == pytest.approx(h + 0.08)
    assert z(steps[3]["touch_down_s"]) == pytest.approx(h)  # lowered over the swing down, done at touchdown
    t = plan.t[(plan.t > steps[3]["lift_off_s"]) & (plan.t < steps[3]["touch_down_s"])]
    assert np.all(np.diff(gait.base_height(t).pos[:, 0]) < 0)  # smoothly, all the way


def test_stepping_down_an_8_cm_block_at_0_35_m_walks():
    """The replay of that walk stands (its hips ask up to 1.86 times their 150 N m at the end of the
    swing down: the drives saturate and it is off the plan) and, with unlimited drives, follows the plan."""
    from walkgen.validation import ReplayOptions, validate_plan_table

    table = plan_walk(_walk(STEP_DOWN)).to_table()
    assert table.meta["feedforward_effort"]["joints_over_limit"] == ["l_hip", "r_hip"]
    limited = validate_plan_table(table)
    assert limited.walked and "saturated" in limited.verdict
    free = validate_plan_table(table, ReplayOptions(torque_limits=False))
    assert free.followed_plan, free.verdict


@pytest.mark.parametrize("name", EXAMPLE_PARAMS)
def test_example_plans_exactly(examples, name):
    plan, path = examples[name]
    assert plan.max_zmp_error() <= 1e-9  # the planner's own measure
    assert plan.max_constraint_residual() <= 1e-9
    table = read_plan_csv(path)
    robot = load_robot(plan.meta["robot"]["name"])
    # Independent evaluation from plan.csv alone, on the same plane definition.
    assert evaluate(table, robot).max_error() <= 1e-9
    raised = any(fs["z"] != 0 for fs in plan.meta["footsteps"])
    assert ("zmp_ref_z" in table.columns) == raised
    # plan.json: every footstep's full pose and timing, and the terrain.
    meta = table.meta
    steps = [f for f in meta["footsteps"] if f["step"] > 0]
    assert len(steps) == WalkDescription.from_toml(EXAMPLES / f"{name}.toml").n_steps
    assert all({"x", "y", "z", "yaw", "single_support", "double_support", "lift_off_s", "touch_down_s"} <= set(f)
               for f in steps)
    boxes = meta["terrain"]["boxes"]
    assert boxes[0]["name"] == "floor" and boxes[0]["top"] == 0.0
    assert len(boxes) - 1 == len({f["z"] for f in steps if f["z"] > 0}) or len(boxes) > 1 or not raised


@pytest.mark.parametrize("name", EXAMPLE_PARAMS)
def test_knees_keep_their_branch(examples, name):
    """Bent like a human's knee (positive angle) at every sample, with a margin from straight."""
    plan, _ = examples[name]
    names = plan.coordinate_names
    knees = [i for i, n in enumerate(names) if n in ("l_knee", "r_knee", "leg_left_4_joint", "leg_right_4_joint")]
    assert len(knees) == 2
    assert np.min(plan.q[:, knees]) > 0.1


def _zmp_on_plane(robot, table):
    """The ZMP on the plane zmp_ref_z by Pinocchio's centroidal dynamics at the samples' central
    differences (a second, continuous-time path: agrees to O(h^2))."""
    from walkgen.planner.discrete import finite_difference_velocity
    from walkgen.planner.zmp import multibody_zmp

    model = robot.model
    data = model.createData()
    q = table.q()
    if not robot.planar:
        q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
    v, a = finite_difference_velocity(model, q, table.dt)
    plane = table.columns.get("zmp_ref_z", np.zeros(len(q)))
    return np.array([multibody_zmp(model, data, q[k], v[k], a[k], plane[k]) for k in range(1, len(q) - 1)])


@pytest.mark.parametrize("name", [on_example(n) for n in ("planar_stairs_up", "talos_stairs", "planar_stairs_down",
                                                           "talos_stairs_down")])
def test_stairs_zmp_is_on_the_treads_plane(examples, name):
    plan, path = examples[name]
    table = read_plan_csv(path)
    robot = load_robot(plan.meta["robot"]["name"])
    z = table.columns["zmp_ref_z"]
    assert z.max() == pytest.approx(max(f["z"] for f in plan.meta["footsteps"]))
    n = 1 if robot.planar else 2
    ref = np.column_stack([table.columns["zmp_ref_x"], table.columns.get("zmp_ref_y", 0 * z)])[1:-1, :n]
    zmp = _zmp_on_plane(robot, table)[:, :n]
    assert np.max(np.abs(zmp - ref)) < 2e-3  # continuous form vs sampled motion, 5 ms steps
    # On the ground plane instead, the error would be large where the body accelerates.
    flat = evaluate(type(table)(table.path, {k: v for k, v in table.columns.items() if k != "zmp_ref_z"},
                                table.coordinate_names), robot)
    assert flat.max_error() > 1e-4


def _sole_polygons(robot, q):
    """Per side, (T, 4, 3) sole corners and (T,) sole heights by Pinocchio forward kinematics."""
    model, data = robot.model, robot.model.createData()
    L, W = robot.sole_length, robot.sole_width
    local = np.array([[-L / 2, -W / 2, 0], [L / 2, -W / 2, 0], [L / 2, W / 2, 0], [-L / 2, W / 2, 0]])
    out = {s: np.empty((len(q), 4, 3)) for s in robot.sole_frames}
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for s, frame in robot.sole_frames.items():
            M = data.oMf[robot.frame_id(frame)]
            out[s][k] = (M.rotation @ local.T).T + M.translation
    return out


@pytest.mark.parametrize("name", [on_example(n) for n in ("planar_stairs_up", "planar_block", "talos_stairs",
                                                           "planar_stairs_down", "talos_stairs_down")])
def test_swing_soles_clear_the_tread_boxes(examples, name):
    """Against the geometry: the sole's corners (forward kinematics of plan.csv) below a box's top
    keep EDGE_CLEARANCE from its footprint; above it, the sole only touches a box it stands on."""
    plan, path = examples[name]
    table = read_plan_csv(path)
    robot = load_robot(plan.meta["robot"]["name"])
    q = table.q()
    if not robot.planar:
        q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
    boxes = [Box.from_dict(b) for b in table.meta["terrain"]["boxes"] if b["name"] != "floor"]
    assert boxes
    corners = _sole_polygons(robot, q)
    contact = {"left": table.columns["left_contact"] > 0.5, "right": table.columns["right_contact"] > 0.5}
    worst = np.inf
    for side, c in corners.items():
        for k in np.flatnonzero(~contact[side]):
            poly, z = c[k, :, :2], c[k, :, 2].min()
            for box in boxes:
                d = polygon_distance(poly, box.corners_xy())
                if z < box.top - 1e-6:  # below the top: beside the box, with the margin
                    worst = min(worst, d)
                elif d == 0.0:  # above the top and over the box: resting on it, or lifted off
                    assert z >= box.top - 1e-6
    assert worst >= EDGE_CLEARANCE - 1e-6


#: Examples whose replay is off the plan by their touchdowns alone: talos_timing's slow first
#: swing (1.0 s) lands 40 ms early and its foot carries up to 8 % of the weight for 35 ms before
#: the planned touchdown (docs/limits.md, "Touchdowns on time").
EARLY_TOUCHDOWNS = {"talos_timing"}


@pytest.mark.parametrize("name", EXAMPLE_PARAMS)
def test_example_replays_walked_and_followed(replays, name):
    r = replays[name]
    assert r.walked, r.fall_message
    assert r.metrics["plan_soles_in_ground"] is None  # every stance sole on its tread, every swing above the terrain
    if name in EARLY_TOUCHDOWNS:
        assert r.tracking_issue.startswith("the left swing foot carried more than 5% of the weight for 35 ms "
                                           "before its planned touchdown"), r.verdict
    else:
        assert r.followed_plan, r.verdict
    limit = 0.02 if "planar" in name else 0.03
    assert r.metrics["cop_rms_error_m"] < limit


@uses_example("planar_stairs_up")
def test_example_terrain_is_in_mujoco(examples):
    from walkgen.models.terrain import terrain_geom_ids
    from walkgen.validation.options import ReplayOptions
    from walkgen.validation.robots import replay_robot

    plan, path = examples["planar_stairs_up"]
    boxes = read_plan_csv(path).meta["terrain"]["boxes"]
    rr = replay_robot("paper_biped")
    m = rr.load_model(ReplayOptions().contact, 0.001, 0.0, terrain=boxes)
    ids = terrain_geom_ids(m)
    assert len(ids) == len(boxes) - 1
    tops = sorted(float(m.geom_pos[i][2] + m.geom_size[i][2]) for i in ids)
    assert tops == pytest.approx(sorted(b["top"] for b in boxes[1:]))


# ---------------------------------------------------------------------- refusals


def _main(*args):
    """The command line's entry point in this process (cheaper than a process per case)."""
    import contextlib
    import io

    from walkgen.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(list(args))
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


@pytest.mark.xdist_group("preloaded_python")
def test_step_too_long_for_its_timing_exits_2_before_newton(tmp_path, preloaded_python):
    """It used to end in exit 1, 'line search found no decrease', after 14 Newton iterations."""
    # the real command line in a process of its own (forked from one with the heavy libraries loaded)
    r = preloaded_python.walkgen("plan", "--step-length", "0.40", "-q", "-o", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "footstep 1" in lines[0] and "too long for its timing" in lines[0]
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_newton_blocked_by_reach_is_refused_as_bad_input(monkeypatch):
    """Should the pendulum estimate let a too-long step through, Newton stalls because every
    step it tries takes a leg out of reach: that too is refused (exit 2), naming the footstep."""
    import walkgen.planner.api as api

    monkeypatch.setattr(api, "check_pendulum", lambda *args: None)  # as if the estimate had passed it
    with pytest.raises(UnreachableStepError, match=r"footstep 2 \(right foot to x = 0.780 m\) is too long for its "
                                                   r"timing: .* the right leg is out of reach") as info:
        plan_walk(WalkDescription(step_length=0.39, steps=3, sample_period=0.01))  # 3 steps, 10 ms: cheaper
    assert info.value.exit_code == 2


REFUSALS = {
    "crossing": ('robot = "talos"\n[[footstep]]\nfoot = "left"\nx = 0.1\ny = -0.1\n', "crosses the feet"),
    "overlap": ('robot = "talos"\n[[footstep]]\nfoot = "left"\nx = 0.1\ny = 0.0\n', "the soles overlap by 44.8 mm"),
    "turn": ('robot = "talos"\n[[footstep]]\nfoot = "left"\nx = 0.1\ny = 0.3\nyaw = -0.7\n',
             "beyond the left hip's yaw range"),
    "reach": ('[[footstep]]\nfoot = "left"\nx = 0.3\nz = 0.3\n', "is out of reach by 0.051 m"),
    "under_tread": ('[[footstep]]\nfoot = "left"\nx = 0.2\nz = 0.05\n',
                    "the standing left foot rests under the 0.050 m tread of footstep 1"),
    "pulling": ('single_support = 0.3\ndouble_support = 0.1\n[[footstep]]\nfoot = "left"\n'
                'x = 0.25\nz = 0.1\n', "needs the ground to pull"),
    "fast_rise": ('single_support = 0.3\ndouble_support = 0.1\nstand_after = 0.1\nfoot_lift = 0.02\n'
                  '[[footstep]]\nfoot = "left"\nx = 0.25\nz = 0.1\n', "changes height too fast"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_infeasible_footsteps_exit_2_with_the_cause(tmp_path, case):
    text, cause = REFUSALS[case]
    cfg = tmp_path / "walk.toml"
    cfg.write_text(text)
    r = _main("plan", str(cfg), "-q", "-o", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and cause in lines[0] and "footstep 1" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_rise_the_knee_cannot_make_exits_2(tmp_path):
    """A 0.55 m foot lift folds the swing leg beyond the knee's flexion limit where the ZMP puts the base."""
    r = _main("plan", "-q", "-o", str(tmp_path / "out"), str(_write(tmp_path, "foot_lift = 0.55\n")))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "footstep 1" in lines[0] and "a rise the knee cannot make" in lines[0]
    assert not (tmp_path / "out").exists()


def _write(tmp_path, text: str) -> Path:
    cfg = tmp_path / "walk.toml"
    cfg.write_text(text)
    return cfg


@uses_example("planar_stairs_up")
def test_validate_refuses_a_stairs_plan_without_its_plan_json(examples, tmp_path):
    _, path = examples["planar_stairs_up"]
    lone = tmp_path / "plan.csv"
    lone.write_bytes(path.read_bytes())
    r = _main("validate", str(lone), "-q")  # no plan.json: no robot named, refused before the terrain
    assert r.returncode == 2 and "does not say" in r.stderr
    r = _main("validate", str(lone), "--robot", "paper_biped", "-q")  # the robot named, the terrain still unknown
    assert r.returncode == 2
    assert "walks off flat ground" in r.stderr and "no plan.json" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1



@uses_example("talos_turn")
def test_a_plan_that_starts_on_a_tread_is_replayed_standing_on_it(examples):
    """The paper biped up its stairs, replanned in single support on the first tread (z = 0.05 m)
    and in the double support between the second and third (0.10, 0.15 m), each replayed from its
    first sample: the robot is lowered only by the contact's static penetration (under 1 mm) onto
    the tread it stands on and walks. Lowered by its lowest sole's height above z = 0, as before,
    it started 5-10 cm inside the tread and fell at once (a shank in the tread)."""
    plan, _ = examples["planar_stairs_up"]
    for t in (2.55, 3.5):
        result = walkgen.validate(walkgen.replan(plan, t))
        assert -1e-3 < result.sim.base_offset <= 0.0
        assert result.verdict.startswith("walked"), (t, result.verdict)


def test_a_turning_plans_feedforward_is_the_replays(examples):
    """On a walk that turns (the base yawed, so its frame is not the world's), plan.json's
    feed-forward (Pinocchio's inverse dynamics, the root's rows in the base frame) is the torque the
    replay feeds forward (MuJoCo's, the force rows in world axes), to the file's digits."""
    from walkgen.planner.effort import feedforward_torques
    from walkgen.validation.options import ReplayOptions
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for

    plan, _ = examples["talos_turn"]
    table = plan.to_table()
    rr = replay_robot_for(table)
    opts = ReplayOptions().resolved(rr.robot)
    ref = build_reference(table, rr, rr.load_model(opts.contact, 0.001, opts.armature), opts.contact_height)
    yaw = np.unwrap(2 * np.arctan2(plan.q[:, 5], plan.q[:, 6]))
    assert np.ptp(yaw) > 0.5  # it turns
    ff = feedforward_torques(rr.robot, plan.q, plan.v, plan.a, plan.zmp, (), opts.armature)
    assert np.max(np.abs(ff - ref.tau_ff)) < 1e-8 * np.max(np.abs(ref.tau_ff))


# ---------------------------------------------------------------------- files
@pytest.mark.parametrize("name", [on_example("planar_stairs_up"), on_example("talos_turn")])
def test_figures_show_footsteps_and_treads(examples, tmp_path, name):
    import matplotlib.image

    from walkgen.viz.figures import FIGURES, VALIDATION_FIGURES, pixel_size, write_figures

    _, path = examples[name]
    table = read_plan_csv(path)
    paths = write_figures(table, tmp_path)
    assert set(paths) == set(FIGURES) - set(VALIDATION_FIGURES)
    img = np.round(matplotlib.image.imread(paths["footsteps"])[..., :3] * 255).astype(int)
    assert img.shape[1::-1] == pixel_size("footsteps", horizontal=robot_of_plan(table).root.horizontal)
    tread = np.array([0xC9, 0xB9, 0xA3])
    has_tread = np.any(np.all(np.abs(img - tread) <= 2, axis=2))
    assert has_tread == any(b["name"] != "floor" for b in table.meta["terrain"]["boxes"])
    red = (img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)  # right soles
    assert red.sum() > 200


@uses_example("talos_stairs")
def test_recording_draws_terrain_and_every_footstep(examples, tmp_path):
    from rerun.chunk import RrdReader

    from walkgen.viz.recording import record_plan

    _, path = examples["talos_stairs"]
    rrd = record_plan(path, output=tmp_path / "walk.rrd")
    store = RrdReader(str(rrd)).store()
    entities = {str(e) for e in store.schema().entity_paths()}
    assert {"/world/terrain", "/world/footsteps", "/world/footsteps/heading"} <= entities


def test_a_link_on_a_tread_edge_is_a_link_on_the_ground():
    """The replay's contact meter counts tread boxes as ground: a shank resting on a stair edge is
    reported (a fall), a foot on a tread is a foot contact."""
    import mujoco

    from walkgen.models.terrain import terrain_geom_ids
    from walkgen.planner.terrain import Box
    from walkgen.validation.options import ReplayOptions
    from walkgen.validation.replay import ContactMeter
    from walkgen.validation.robots import replay_robot

    rr = replay_robot("paper_biped")
    # A tread under the left foot (x = 0) and ahead a 0.65 m block that the right shank leans
    # on when the right hip is swung forward (shank from x = 0.37 m, z = 0.72 m down to 0.69, 0.47).
    boxes = [Box((0.0, 0.0, 0.025), (0.15, 0.1, 0.025), 0.0, "tread_1"),
             Box((0.55, 0.0, 0.325), (0.1, 0.1, 0.325), 0.0, "tread_2")]
    m = rr.load_model(ReplayOptions().contact, 0.001, 0.0, terrain=boxes)
    assert len(terrain_geom_ids(m)) == 2
    d = mujoco.MjData(m)
    q = load_robot("paper_biped").q_neutral.copy()
    q[1] += 0.05  # the left sole on the 0.05 m tread
    q[6], q[7] = -1.2, 0.3  # right hip forward, knee a little bent: the shank reaches the block
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    meter = ContactMeter(m, rr)
    fz, fx, moment, touching, intruder = meter.measure(d)
    assert intruder >= 0 and m.body(m.geom_bodyid[intruder]).name.startswith("r_")
    d.qpos[:] = q
    d.qpos[6], d.qpos[7] = -0.3, 0.6  # right leg back down: only the left foot on the tread
    d.qpos[1] -= 0.0005
    mujoco.mj_forward(m, d)
    fz, fx, moment, touching, intruder = meter.measure(d)
    assert intruder == -1 and touching[0]


def test_a_walk_newton_stalls_on_names_the_footstep_where_it_stalled(tmp_path):
    """A walk the checks before solving let through but Newton cannot solve (a 0.64 m stride down off
    a 0.06 m tread, the paper biped): still the solver's failure (exit 1), now naming the footstep
    swinging where the ZMP stayed farthest off its course, and what to change (it named only a time)."""
    treads = [(0.28, 0.06), (0.56, 0.12), (0.56, 0.12), (0.84, 0.06), (1.20, 0.0), (1.42, 0.0), (1.68, 0.06),
              (1.68, 0.06)]
    steps = [{"foot": "right" if k % 2 == 0 else "left", "x": x, "z": z} for k, (x, z) in enumerate(treads)]
    steps[3]["single_support"] = steps[4]["single_support"] = 0.8
    walk = tmp_path / "valley.toml"
    walk.write_text('robot = "paper_biped"\n' + "".join(
        "[[footstep]]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in fs.items()) for fs in steps))
    r = _main("plan", "-q", "-o", str(tmp_path / "out"), str(walk))
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "in the single support of footstep 5 (right foot to x = 1.200 m)" in r.stderr
    assert "shorten that step" in r.stderr and not (tmp_path / "out" / "plan.csv").exists()


def test_phase_times_are_the_decimal_times_they_stand_for(g1_plan):
    """The gait's timeline is a sum of phase durations, each sum rounded to the picosecond
    (gait.timeline): plan.json's phase and touchdown times are 1.8 s, not 1.7999999999999998 s."""
    plan, _ = g1_plan
    times = [t for ph in plan.meta["phases"] for t in (ph["t0"], ph["t1"])]
    times += [fs["touch_down_s"] for fs in plan.meta["footsteps"] if fs["step"] > 0]
    assert times and all(len(repr(t)) <= 8 for t in times), [t for t in times if len(repr(t)) > 8]
