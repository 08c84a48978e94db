"""Robots are data: every built-in robot file loads, its MuJoCo model is its Pinocchio model, and
broken files are refused naming what is wrong.

Each MuJoCo model is built from the same URDF as the Pinocchio model; the checks compare the two
at random configurations: every moving body's mass, centre of mass and rotational inertia (world
frame), the mass matrix, the body and sole placements.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pinocchio as pin
import pytest

import walkgen
from walkgen.errors import ConfigError, RobotFileError
from walkgen.models import load_robot, robot_names
from walkgen.models.registry import builtin_files

FILE_ROBOTS = sorted(builtin_files())


def test_the_registry_holds_the_paper_biped_and_every_robot_file():
    assert {"paper_biped", "talos", "g1"} <= set(robot_names())
    assert set(FILE_ROBOTS) == set(robot_names())  # every robot is a robot file
    for name, path in builtin_files().items():
        robot = load_robot(name)
        assert robot.file == str(path) and len(robot.file_sha256) == 64
        assert robot.urdf.urdf.is_file()
    with pytest.raises(ConfigError, match="unknown robot 'asimo'.*g1.*paper_biped.*talos"):
        load_robot("asimo")


@pytest.mark.parametrize("name", FILE_ROBOTS)
def test_mujoco_model_matches_pinocchio(name):
    import mujoco

    from walkgen.models.root import JointMapping
    from walkgen.models.urdf_mujoco import load_mujoco_robot

    robot = load_robot(name)
    root = robot.root
    pm, pd = robot.model, robot.model.createData()
    m = load_mujoco_robot(robot)
    d = mujoco.MjData(m)
    mp = JointMapping.between(pm, m, root)
    assert m.nv == pm.nv and m.nu == pm.nv - root.nv
    assert tuple(m.joint(j).name for j in range(len(root.mujoco_joints))) == root.mujoco_joints
    assert sum(m.body_mass) == pytest.approx(pin.computeTotalMass(pm), abs=1e-9)
    bodies = {j: m.joint(pm.names[j]).bodyid[0] for j in range(1 + root.n_joints, pm.njoints)}
    bodies[root.n_joints] = m.joint(root.mujoco_joints[-1]).bodyid[0]
    for j, b in bodies.items():
        assert m.body_mass[b] == pytest.approx(pm.inertias[j].mass, abs=1e-9), pm.names[j]
    rng = np.random.default_rng(3)
    for _ in range(4):
        dq = rng.normal(size=pm.nv)
        dq[root.nv:] = rng.uniform(-0.5, 0.5, pm.nv - root.nv)
        q = pin.integrate(pm, robot.q_neutral, dq)
        v = rng.normal(size=pm.nv)
        d.qpos[:], d.qvel[:] = root.to_mujoco(mp, q, v)
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        pin.framesForwardKinematics(pm, pd, q)
        for j, b in bodies.items():  # placement, centre of mass and inertia of every moving body
            oMi = pd.oMi[j]
            assert np.max(np.abs(d.xpos[b] - oMi.translation)) < 1e-9, pm.names[j]
            assert np.max(np.abs(d.xipos[b] - oMi.act(pm.inertias[j].lever))) < 1e-9, pm.names[j]
            R = d.ximat[b].reshape(3, 3)
            I_mj = R @ np.diag(m.body_inertia[b]) @ R.T
            I_pin = oMi.rotation @ pm.inertias[j].inertia @ oMi.rotation.T
            assert np.max(np.abs(I_mj - I_pin)) < 1e-9, pm.names[j]
        for side in ("left", "right"):
            frame = pd.oMf[pm.getFrameId(robot.sole_frames[side])]
            assert np.max(np.abs(d.site(f"{side}_sole").xpos - frame.translation)) < 1e-9
            assert np.max(np.abs(d.site(f"{side}_sole").xmat.reshape(3, 3) - frame.rotation)) < 1e-9
        assert np.max(np.abs(d.subtree_com[0] - pin.centerOfMass(pm, pd, q))) < 1e-9
        pin.computeCentroidalMomentum(pm, pd, q, v)
        assert np.max(np.abs(d.subtree_linvel[0] * sum(m.body_mass) - pd.hg.linear)) < 1e-9
        back = root.from_mujoco(mp, *root.to_mujoco(mp, q, v))
        assert np.max(np.abs(back[0] - q)) < 1e-15 and np.max(np.abs(back[1] - v)) < 1e-14
        # Mass matrices: v_mj = T v_pin (a free joint's linear velocity in the world frame).
        M_mj = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_mj)
        T = np.column_stack([root.to_mujoco(mp, q, e)[1] for e in np.eye(pm.nv)])
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(T.T @ M_mj @ T, M_pin, atol=1e-9)



@pytest.mark.parametrize("name", ["paper_biped", *FILE_ROBOTS])
def test_a_stack_of_states_converts_as_each_state(name):
    """The root's conversions and ground reaction take one state or a stack of them (the replay's
    reference and plan.json's feed-forward convert all samples at once): row by row the same
    numbers, bit for bit, as each state alone."""
    from walkgen.models.root import JointMapping
    from walkgen.models.urdf_mujoco import load_mujoco_robot

    robot = load_robot(name)
    root, pm = robot.root, robot.model
    mp = JointMapping.between(pm, load_mujoco_robot(robot), root)
    rng = np.random.default_rng(5)
    q = np.array([pin.integrate(pm, robot.q_neutral, rng.normal(size=pm.nv) * 0.3) for _ in range(5)])
    q[:, 3:7] *= 1.0 + 1e-9 * (not root.planar)  # a quaternion a little off unit norm, as read from a file
    v, a, tau0 = rng.normal(size=(3, 5, pm.nv))
    R = np.array([pin.exp3(w) for w in rng.normal(size=(5, 3))])
    o, point = rng.normal(size=(2, 5, 3))
    stacked = (*root.to_mujoco(mp, q, v, a), *root.ground_reaction(tau0, R, o, point),
               *root.pinocchio_ground_reaction(tau0, R, o, point))
    for k in range(5):
        each = (*root.to_mujoco(mp, q[k], v[k], a[k]), *root.ground_reaction(tau0[k], R[k], o[k], point[k]),
                *root.pinocchio_ground_reaction(tau0[k], R[k], o[k], point[k]))
        for many, one in zip(stacked, each):
            np.testing.assert_array_equal(np.asarray(many)[k], one)

@pytest.mark.parametrize("name", FILE_ROBOTS)
def test_foot_boxes_sit_on_the_soles(name):
    """Each box's bottom face is the sole, so a planned sole at z = 0 touches the floor."""
    import mujoco

    from walkgen.models.root import JointMapping
    from walkgen.models.urdf_mujoco import foot_geoms, load_mujoco_robot

    robot = load_robot(name)
    m = load_mujoco_robot(robot)
    d = mujoco.MjData(m)
    d.qpos[:] = robot.root.to_mujoco(JointMapping.between(robot.model, m, robot.root), robot.q_neutral,
                                     np.zeros(robot.model.nv))[0]
    mujoco.mj_kinematics(m, d)
    for side, geom in foot_geoms().items():
        g = d.geom(geom)
        bottom = g.xpos - g.xmat.reshape(3, 3)[:, 2] * m.geom(geom).size[2]
        assert np.linalg.norm(bottom - d.site(f"{side}_sole").xpos) < 1e-9
        assert abs(bottom[2]) < 1e-9  # the standing posture has its soles on the ground
        assert 2 * m.geom(geom).size[0] == pytest.approx(robot.sole_length)
        assert 2 * m.geom(geom).size[1] == pytest.approx(robot.sole_width)


def test_g1_is_described_without_sole_frames_or_srdf():
    g1 = load_robot("g1")
    assert g1.total_mass == pytest.approx(33.34, abs=0.01) and g1.model.nq == 7 + 29
    assert g1.sole_frames == {"left": "left_sole", "right": "right_sole"}  # added from link + offset
    assert len(g1.planned_joints) == 12 and len(g1.posture_joints) == 17
    data = g1.model.createData()
    pin.framesForwardKinematics(g1.model, data, g1.q_neutral)
    base = data.oMf[g1.model.getFrameId("pelvis")].translation
    for side in ("left", "right"):
        sole = data.oMf[g1.model.getFrameId(g1.sole_frames[side])]
        assert abs(sole.translation[2]) < 1e-12  # on the ground
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-12)  # flat
    assert base[2] == pytest.approx(0.74, abs=1e-9)  # knees bent to the file's base height


# ---------------------------------------------------------------------- broken files
def _copy(tmp_path, name="g1"):
    path = tmp_path / f"{name}.toml"
    shutil.copy(builtin_files()[name], path)
    return path


@pytest.mark.parametrize("edit, fragment", [
    (lambda s: s.replace('sole_link = "left_ankle_roll_link"', 'sole_link = "left_foot_link"'),
     "no link or frame 'left_foot_link'"),
    (lambda s: s.replace('knees = ["left_knee_joint", "right_knee_joint"]', 'knees = ["left_knee"]'),
     "no joint 'left_knee'"),
    (lambda s: s.replace("sole_width = 0.06\n", ""), "missing key 'legs.sole_width'"),
    (lambda s: s.replace('file = "urdf/g1_29dof_rev_1_0.urdf"', 'file = "urdf/g2.urdf"'), "g2.urdf' does not exist"),
    (lambda s: s.replace('joints = ["waist_*"]', 'joints = ["torso_*"]'), "no joint of the URDF matches 'torso_*'"),
    (lambda s: s.replace("[walk]", "[walk]\nstride = 2"), "unknown key 'walk.stride'"),
    (lambda s: s.replace("base_height = 0.74", "base_height = 0.95"), "higher than the straight-leg"),
    (lambda s: s.replace("name = \"g1\"", "name = 1"), "key 'name' must be a string"),
])
def test_broken_robot_files_name_the_cause(tmp_path, edit, fragment):
    path = _copy(tmp_path)
    path.write_text(edit(path.read_text()))
    with pytest.raises(RobotFileError, match=fragment.replace("(", r"\(").replace("[", r"\[").replace("*", r"\*")):
        load_robot(str(path))


@pytest.mark.parametrize("edit, fragment", [
    (lambda s: s.replace('state = "half_sitting"', 'state = "sitting"'),
     "the SRDF has no group state 'sitting'; it has: half_sitting"),
    (lambda s: s.replace('state = "half_sitting"',
                         'state = "half_sitting"\nangles = { leg_left_4_joint = 0.0, leg_right_4_joint = 0.0 }'),
     "the left knee 'leg_left_4_joint' is straight standing"),
    (lambda s: s.replace('state = "half_sitting"', 'state = "half_sitting"\nangles = { leg_right_4_joint = 0.03 }'),
     "the right knee 'leg_right_4_joint' is straight standing (flexed +0.030 rad"),
])
def test_broken_talos_postures_name_the_cause(tmp_path, edit, fragment):
    """A misspelt SRDF state lists the file's states; a knee standing straight (a singularity of the leg,
    where the planner's Newton steps cannot change its length) is refused before any plan."""
    from walkgen.robot_check import check_robot

    path = _copy(tmp_path, "talos")
    path.write_text(edit(path.read_text()))
    for door in (check_robot, lambda p: walkgen.plan(robot=p)):  # `robot check`, then before the plan's DAE
        with pytest.raises(RobotFileError, match=re.escape(fragment)):
            door(str(path))


def test_a_user_file_with_a_relative_urdf_path(tmp_path):
    """A robot file next to its own URDF copy: relative paths resolve relative to the robot file."""
    src = builtin_files()["g1"]
    g1 = load_robot("g1")
    (tmp_path / "urdf").mkdir()
    urdf_text = g1.urdf.urdf.read_text()
    (tmp_path / "urdf" / "my_g1.urdf").write_text(urdf_text)
    text = src.read_text().replace('package = "g1_description"\nfile = "urdf/g1_29dof_rev_1_0.urdf"',
                                   f'path = "urdf/my_g1.urdf"\npackage_dirs = ["{g1.urdf.package_dirs[0]}"]')
    text = text.replace('name = "g1"', 'name = "my_g1"')
    (tmp_path / "my_g1.toml").write_text(text)
    mine = load_robot(str(tmp_path / "my_g1.toml"))
    assert mine.name == "my_g1" and mine.urdf.urdf == (tmp_path / "urdf" / "my_g1.urdf").resolve()
    np.testing.assert_allclose(mine.q_neutral, g1.q_neutral, atol=1e-12)


# ---------------------------------------------------------------------- walkgen robot check
@pytest.mark.parametrize("name", ["paper_biped", *FILE_ROBOTS])
def test_robot_check_passes_for_every_builtin_robot(name, capsys):
    from walkgen.cli import main

    assert main(["robot", "check", name]) == 0
    out = capsys.readouterr().out
    assert "check passed" in out and "inside the support polygon" in out
    for key in ("mass", "leg length", "left sole", "right sole", "standing CoM", "step reach", "sensors"):
        assert key in out, key
    assert "MuJoCo model" in out and "inertia balanced" not in out  # built from the URDF as it is


def test_robot_check_measures_what_it_prints():
    """The check's numbers, recomputed independently: mass from the URDF, margin from the soles."""
    from walkgen.robot_check import check_robot

    c = check_robot("g1")
    assert c.robot.total_mass == pytest.approx(33.341, abs=1e-3)
    # Soles 0.237 m apart, 0.06 m wide; the CoM is over the middle, so the nearest edge is the
    # front or back one: half the sole length minus the CoM's x offset from the sole centres.
    x_off = c.com[0] - c.soles["left"][0]
    assert c.margin == pytest.approx(min(0.085 - abs(x_off), 0.237 / 2 + 0.03 - abs(c.com[1])), abs=1e-6)
    assert c.walk_step_length < c.step_reach < 2 * c.robot.leg_reach


@pytest.mark.parametrize("edit, fragment", [
    (lambda s: s.replace('hip = "left_hip_pitch_link"', 'hip = "left_hip_link"'), "no link or frame 'left_hip_link'"),
    (lambda s: s.replace("[legs.right]", "[legs.rite]"), "unknown key 'legs.rite'"),
    (lambda s: s.replace('file = "urdf/g1_29dof_rev_1_0.urdf"', 'file = "urdf/none.urdf"'),
     "none.urdf' does not exist"),
    (lambda s: s.replace("step_length = 0.15", "step_length = 0.7"), "out of the legs' reach"),
    (lambda s: s.replace("sole_offset = [0.035, 0.0, -0.035]", "sole_offset = [0.3, 0.0, -0.035]"),
     "cannot stand in its posture"),
    (lambda s: s.replace("sole_offset = [0.035, 0.0, -0.035]",
                         "sole_offset = [0.035, 0.0, -0.035]\nsole_rpy = [0, 0, 1.57]"),
     "is turned 1.57 rad from the world's axes"),
    (lambda s: s.replace('joints = ["waist_*"]\nsaturation_error = 0.05',
                         'joints = ["waist_*"]\nsaturation_error = 0.05\neffort = -1'),
     "'replay.gains[3].effort' must be positive"),
    (lambda s: s.replace("[walk]\nbase_height = 0.72\n", "[walk]\nbase_height = 0.85\n"),
     "its walk's base height 0.850 m is out of the legs' reach even standing, with no step (the base height"),
    (lambda s: s.replace("[replay]\n", "[replay.contact]\nsolref_timeconst = 0.0005\n\n[replay]\n"),
     "[replay.contact]: contact time constant 0.0005 s is shorter than twice the timestep"),
])
def test_robot_check_fails_clearly_on_broken_files(tmp_path, capsys, edit, fragment):
    from walkgen.cli import main

    path = _copy(tmp_path)
    path.write_text(edit(path.read_text()))
    assert main(["robot", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_users_robot_file_plans_and_replays_by_path(tmp_path, capsys):
    """walkgen plan --robot PATH.toml; validate takes the robot from plan.json (file and hash);
    a robot file edited since the plan is refused unless --robot names the robot again."""
    from walkgen.cli import main

    robot_file = tmp_path / "my_g1.toml"
    robot_file.write_text(builtin_files()["g1"].read_text().replace('name = "g1"', 'name = "my_g1"'))
    out = tmp_path / "plan"
    assert main(["plan", "--robot", str(robot_file), "--steps", "2", "-o", str(out), "-q"]) == 0
    meta = json.loads((out / "plan.json").read_text())
    assert meta["robot"]["name"] == "my_g1" and meta["robot"]["file"] == str(robot_file.resolve())
    assert meta["walk"]["base_height"] == pytest.approx(0.72)  # the file's walk defaults
    capsys.readouterr()
    assert main(["validate", str(out / "plan.csv"), "-q"]) == 0
    assert json.loads((out / "validation.json").read_text())["plan"]["robot"] == "my_g1"
    robot_file.write_text(robot_file.read_text().replace("armature = 0.05", "armature = 0.04"))
    capsys.readouterr()
    assert main(["validate", str(out / "plan.csv"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "has changed since" in err and "Traceback" not in err
    assert main(["validate", str(out / "plan.csv"), "-q", "--robot", str(robot_file)]) == 0


def test_docs_show_the_g1_file_as_it_is():
    """docs/robots.md's worked example is the shipped file, byte for byte."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "robots.md").read_text()
    assert "```toml\n" + builtin_files()["g1"].read_text() + "```" in doc


@pytest.mark.xdist_group("romeo")
def test_a_robot_file_written_from_the_docs_walks(capsys, romeo_plan):
    """tests/robots/romeo.toml, a humanoid that is not built in, written from docs/robots.md:
    robot check passes; its walk plans exactly and replays in MuJoCo (walked, followed the plan).
    Every joint stays inside its URDF limits (a plan beyond one is refused: tests/test_limits.py)."""
    from pathlib import Path

    from walkgen.cli import main

    robot_file = Path(__file__).resolve().parent / "robots" / "romeo.toml"
    assert main(["robot", "check", str(robot_file)]) == 0
    assert "inertia balanced by MuJoCo" in capsys.readouterr().out  # said, not hidden
    out, planned = romeo_plan  # walkgen plan --robot tests/robots/romeo.toml --steps 3
    assert planned.returncode == 0, planned.stderr
    printed = planned.stdout
    meta = json.loads((out / "plan.json").read_text())
    assert meta["summary"]["max_zmp_error_m"] <= meta["solver"]["tolerance_m"]
    assert meta["joints_beyond_limits"] == {} and "joints beyond their limits" not in printed
    assert main(["validate", str(out / "plan.csv"), "-q"]) == 0
    doc = json.loads((out / "validation.json").read_text())
    assert doc["plan"]["robot"] == "romeo" and doc["followed_plan"], doc["tracking_issue"]


def test_bad_values_in_a_robot_file_are_named_with_the_file(tmp_path):
    """[walk] values are checked by the planner when it builds a walk, naming the robot file; their
    names and types when the file is read."""
    from walkgen.planner import WalkDescription

    path = _copy(tmp_path)
    path.write_text(path.read_text().replace("single_support = 0.7", "single_support = -0.7"))
    with pytest.raises(ConfigError, match=r"g1.toml'.*\[walk\].*single_support.*positive"):
        WalkDescription(robot=str(path))
    path.write_text(path.read_text().replace("single_support = -0.7", "single_support = \"long\""))
    with pytest.raises(RobotFileError, match=r"g1.toml'.*'walk.single_support' must be a number"):
        load_robot(str(path))
    path.write_text(_copy(tmp_path).read_text().replace("[replay]", "[replay]\ncontact = { condim = 5 }"))
    with pytest.raises(RobotFileError, match=r"g1.toml'.*condim must be one of"):
        load_robot(str(path))
    # a stabilizer gain is read only by a stabilized replay: robot check names a misspelt one (it passed)
    from walkgen.robot_check import check_robot

    path.write_text(_copy(tmp_path).read_text() + "\n[replay.stabilizer]\ndcmm = 2.0\n")
    load_robot(str(path))  # (the file itself reads)
    with pytest.raises(RobotFileError, match=r"g1.toml.*\[replay.stabilizer\]: unknown stabilizer gain 'dcmm'"):
        check_robot(str(path))


def test_a_plan_names_its_builtin_robot_wherever_the_package_is(tmp_path):
    """plan.json of a built-in robot made elsewhere (another checkout): the robot is found by name
    while its file's hash is the same; a plan of an older version of the robot is refused."""
    from walkgen.errors import PlanFileError
    from walkgen.models import robot_of_plan
    from walkgen.planner.plan import PlanTable

    g1 = load_robot("g1")
    cols = {c: np.zeros(3) for c in ("t", *g1.coordinate_names)}
    elsewhere = {**g1.identity(), "file": "/another/checkout/models/robots/g1.toml"}
    assert robot_of_plan(PlanTable("p", cols, g1.coordinate_names, meta={"robot": elsewhere})) is g1
    older = {**elsewhere, "sha256": "0" * 64}
    with pytest.raises(PlanFileError, match="built-in 'g1' has changed since"):
        robot_of_plan(PlanTable("p", cols, g1.coordinate_names, meta={"robot": older}))
    assert robot_of_plan(PlanTable("p", cols, g1.coordinate_names, meta={"robot": older}), "g1") is g1


def test_replay_options_and_replay_robots_do_not_import_each_other():
    """The options' defaults come from the robot's description (walkgen.models), not from the
    replay's robot classes: neither module imports the other (the old options <-> robots cycle)."""
    import ast
    from pathlib import Path

    from walkgen.validation.options import ReplayOptions

    folder = Path(__file__).resolve().parents[1] / "validate"

    def imports(name: str) -> set:
        tree = ast.parse((folder / name).read_text())
        return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
               {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}

    assert "walkgen.validation.robots" not in imports("options.py")
    assert "walkgen.validation.options" not in imports("robots.py")
    o = ReplayOptions(robot="g1").resolved()
    assert o.armature == load_robot("g1").replay.armature and o.contact.friction == 1.0


def test_package_uris_of_a_users_urdf_resolve_in_its_ros_layout(tmp_path, capsys):
    """ws/my_g1/urdf/my_g1.urdf with package://my_g1/meshes/...: MuJoCo and Rerun find the meshes
    with no package_dirs given."""
    from walkgen.cli import main
    from walkgen.viz.meshes import load_meshes

    g1 = load_robot("g1")
    pkg = tmp_path / "ws" / "my_g1"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").symlink_to(g1.urdf.urdf.parents[1] / "meshes")
    text = g1.urdf.urdf.read_text().replace("package://example-robot-data/robots/g1_description/", "package://my_g1/")
    (pkg / "urdf" / "my_g1.urdf").write_text(text)
    robot_file = tmp_path / "my_g1.toml"
    robot_file.write_text(builtin_files()["g1"].read_text().replace(
        'package = "g1_description"\nfile = "urdf/g1_29dof_rev_1_0.urdf"', 'path = "ws/my_g1/urdf/my_g1.urdf"'))
    assert main(["robot", "check", str(robot_file)]) == 0, capsys.readouterr().err  # MuJoCo reads the meshes
    mine = load_robot(str(robot_file))
    meshes = load_meshes(mine, "world/planned/robot", "planned/")  # Rerun reads them
    assert len(meshes.mesh_paths) >= 30


def test_robot_check_notes_a_model_with_nothing_to_collide_but_the_soles(tmp_path, capsys):
    """A robot whose MuJoCo model touches the ground with its sole boxes only (a URDF with no collision
    geometry, or collisions = "soles") is noted: a knee on the ground is then no contact. A URDF
    without geometry also leaves the replanner's leg check nothing to keep apart."""
    from walkgen.cli import main

    assert main(["robot", "check", "g1"]) == 0
    assert "no collision geometry" not in capsys.readouterr().out
    path = _copy(tmp_path)
    path.write_text(path.read_text().replace("[replay]\n", '[replay]\ncollisions = "soles"\n'))
    assert main(["robot", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "the MuJoCo model has no collision geometry but the sole boxes" in out
    assert "the legs have no collision geometry" not in out  # the URDF's are still there for the leg check


def test_robot_check_notes_mesh_files_it_cannot_find(tmp_path, capsys):
    """A URDF read from its own path with package:// folders that do not hold its meshes: MuJoCo refuses
    the collision meshes it cannot open; visual meshes only (collisions = "soles") are noted, how many
    and where they were looked for (they passed in silence, and the recording then failed)."""
    from walkgen.cli import main

    g1 = load_robot("g1")
    path = _copy(tmp_path)
    path.write_text(path.read_text().replace('package = "g1_description"\nfile = "urdf/g1_29dof_rev_1_0.urdf"',
                                             f'path = "{g1.urdf.urdf}"\npackage_dirs = ["{tmp_path}"]'))
    assert main(["robot", "check", str(path)]) == 2  # MuJoCo reads the collision meshes: its error names one
    assert "Error opening file" in capsys.readouterr().err
    path.write_text(path.read_text().replace("[replay]\n", '[replay]\ncollisions = "soles"\n'))  # visuals only
    assert main(["robot", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "mesh files of the URDF cannot be found" in out and "give [urdf] package_dirs" in out
    assert main(["robot", "check", "g1"]) == 0
    assert "cannot be found" not in capsys.readouterr().out


def test_robot_check_prints_every_sensor_number_and_no_empty_source(tmp_path, capsys):
    """The `sensors` row of `walkgen robot check`: every number of the sensors (it left out the biases,
    latencies and the encoders' noise) and no stray ": " before them when the robot file's
    [sensors] gives no source."""
    from pathlib import Path

    from walkgen.cli import main
    from walkgen.models.sensors import GENERIC_SENSORS

    folder = Path(__file__).resolve().parents[1] / "models" / "robots"
    text = (folder / "paper_biped.toml").read_text().replace('name = "paper_biped"', 'name = "sensed"')
    path = tmp_path / "sensed.toml"
    path.write_text(text.replace('path = "paper_biped.urdf"', f'path = "{folder}/paper_biped.urdf"')
                    + "\n[sensors.encoders]\nnoise = 0.001\nlatency = 0.002\n[sensors.imu]\ngyro_bias = 1e-4\n"
                      "[sensors.feet]\ntorque_bias = 0.3\nrate = 500.0\n")
    assert main(["robot", "check", str(path)]) == 0
    (row,) = [line.split(None, 1)[1] for line in capsys.readouterr().out.splitlines()
              if line.strip().startswith("sensors")]
    assert row == ("encoders 4.79e-05 rad resolution, 0.001 rad noise, 1000 Hz, latency 2 ms; IMU gyro 2.44e-04 "
                   "rad/s/sqrt(Hz), bias 1.00e-04 rad/s, accel 1.72e-03 m/s^2/sqrt(Hz), bias 9.81e-03 m/s^2, 1000 Hz, "
                   "latency 1 ms; feet force 0.5 N noise, 2 N bias, moment 0.02 N m noise, 0.3 N m bias, 500 Hz, "
                   "latency 1 ms")
    assert GENERIC_SENSORS.describe().startswith("generic research biped: 17-bit joint encoders, Bosch BMI088-class "
                                                 "MEMS IMU, strain-gauge F/T: encoders 4.79e-05 rad resolution, 0 "
                                                 "rad noise, 1000 Hz, latency 0 ms; IMU gyro")
