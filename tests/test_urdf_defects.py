"""URDF defects named and handled: a body with mass and a zero inertia (named, or repaired on
request), SRDF joints the URDF lacks (warned), a tilted SRDF posture (explained as such), an empty
``<texture />`` (dropped for Rerun), a user's own copy of a URDF with relative mesh paths, and a
walk file naming its robot file relative to its own folder. Every file is written at test time
from example-robot-data's Talos and G1."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from helpers import run_main

from walkgen.errors import RobotFileError
from walkgen.models import load_robot
from walkgen.models.registry import builtin_files
from walkgen.models.robot_file import example_robot_data_root

ZEROED = "leg_left_3_link"  # a moving link without fixed children: its body's inertia is its own


def _talos_file(folder, urdf_text: str, extra_urdf: str = "", srdf: str | None = None):
    """A copy of talos.toml reading ``urdf_text`` (and ``srdf``, if given) from ``folder``."""
    (folder / "talos.urdf").write_text(urdf_text)
    text = builtin_files()["talos"].read_text().replace(
        'package = "talos_data"\nfile = "robots/talos_reduced.urdf"',
        f'path = "talos.urdf"\npackage_dirs = ["{example_robot_data_root()}"]{extra_urdf}')
    if srdf is not None:
        (folder / "talos.srdf").write_text(srdf)
        text = text.replace('srdf = { package = "talos_data", file = "srdf/talos.srdf" }',
                            'srdf = { path = "talos.srdf" }')
    path = folder / "talos.toml"
    path.write_text(text)
    return path


def _zeroed(link: str) -> str:
    """Talos's URDF with ``link``'s inertia tensor zeroed."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    inertia = next(lk for lk in root.findall("link") if lk.get("name") == link).find("inertial/inertia")
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        inertia.set(key, "0")
    return ET.tostring(root, encoding="unicode")


def _add_revolute(root: ET.Element, name: str, parent: str, child: str, axis: str) -> None:
    """A revolute joint ``name`` about ``axis`` from link ``parent`` to link ``child`` added to a URDF."""
    joint = ET.SubElement(root, "joint", name=name, type="revolute")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "axis", xyz=axis)
    ET.SubElement(joint, "limit", lower="-0.5", upper="0.5", effort="100", velocity="5")


def _body_inertia(robot, link: str) -> np.ndarray:
    frame = robot.model.frames[robot.model.getFrameId(link)]
    return robot.model.inertias[frame.parentJoint].inertia


def test_a_zero_inertia_is_named_and_repaired_from_the_mirror_twin(tmp_path):
    """Named with its tensor before MuJoCo's 'inertia must have positive eigenvalues'; the twin
    repair reflects the right leg's tensor through the sagittal plane: Talos's own left tensor."""
    text = _zeroed(ZEROED)
    path = _talos_file(tmp_path, text)
    with pytest.raises(RobotFileError, match=rf"link '{ZEROED}' \(6.82734 kg\) has inertia ixx=0 ixy=0 .*"
                                             r"repair_inertia = \"geometry\""):
        load_robot(str(path))
    path = _talos_file(tmp_path, text, '\nrepair_inertia = "twin"')
    robot = load_robot(str(path))
    assert any(f"'{ZEROED}'" in n and "twin 'leg_right_3_link', mirrored" in n for n in robot.notes)
    np.testing.assert_allclose(_body_inertia(robot, ZEROED), _body_inertia(load_robot("talos"), ZEROED), atol=1e-12)
    check = run_main("robot", "check", path)
    assert check.returncode == 0 and "repaired from its twin" in check.stdout, check.stderr  # MuJoCo builds
    (tmp_path / "valid").mkdir()
    path = _talos_file(tmp_path / "valid", load_robot("talos").urdf.urdf.read_text(), '\nrepair_inertia = "twin"')
    with pytest.raises(RobotFileError, match="every body of the URDF has a valid inertia, there is nothing to repair"):
        load_robot(str(path))  # an option that cannot act is refused


def test_a_link_mujoco_refuses_is_named_though_pinocchio_merges_it(tmp_path):
    """A link fixed to a moving one (Talos's wrist force-torque link, 0.1 kg) with a zero tensor but
    for an ixz of 1e-20, as iCub's ankles have: Pinocchio merges it into the wrist's body, which is
    positive definite, but MuJoCo checks each URDF link's own tensor with a product of inertia
    ('inertia must have positive eigenvalues' in fullinertia, naming none). It is named with the
    others when the robot file is read, in one pass (on iCub it came only after a first round of
    repairs, with the MuJoCo model); a diagonal tensor of zeros, which MuJoCo merges, is not."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    inertia = next(lk for lk in root.findall("link") if lk.get("name") == "wrist_left_ft_link").find("inertial/inertia")
    for key in ("ixx", "ixy", "iyy", "iyz", "izz"):
        inertia.set(key, "0")
    inertia.set("ixz", "1e-20")
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotFileError, match=r"link 'wrist_left_ft_link' \(0.1 kg\) has inertia ixx=0 ixy=0 ixz=1e-20"):
        load_robot(str(path))
    check = run_main("robot", "check", path)
    assert check.returncode == 2 and "Traceback" not in check.stderr
    assert "link 'wrist_left_ft_link' (0.1 kg) has inertia ixx=0 ixy=0 ixz=1e-20" in check.stderr, check.stderr
    inertia.set("ixz", "0")  # Talos's own: zeros, merged by both
    load_robot(str(_talos_file(tmp_path, ET.tostring(root, encoding="unicode"))))


def test_a_zero_inertia_repaired_from_the_collision_geometry(tmp_path):
    """A uniform solid of the link's mass in its collision mesh: positive, and of the size of the
    vendor's tensor (its principal moments within a factor of 2)."""
    robot = load_robot(str(_talos_file(tmp_path, _zeroed(ZEROED), '\nrepair_inertia = "geometry"')))
    before = _body_inertia(load_robot("talos"), ZEROED)
    assert any("repaired from its collision mesh" in n for n in robot.notes)
    mine, theirs = np.linalg.eigvalsh(_body_inertia(robot, ZEROED)), np.linalg.eigvalsh(before)
    assert mine[0] > 0 and np.all(mine / theirs < 2) and np.all(mine / theirs > 0.5), (mine, theirs)
    from walkgen.models.urdf_mujoco import load_mujoco_robot

    m = load_mujoco_robot(robot)
    np.testing.assert_allclose(np.sort(m.body_inertia[m.joint("leg_left_3_joint").bodyid[0]]), mine, rtol=1e-6)


def test_a_geometry_repair_that_cannot_act_says_why(tmp_path):
    """repair_inertia = "geometry" on a zeroed link whose collision mesh MuJoCo cannot read (a COLLADA
    file, as iCub's are), and on one with no collision geometry: each link is named with why its
    geometry gave no tensor (before, the message was the one without the repair, advising it)."""
    root = ET.fromstring(_zeroed(ZEROED))
    link = next(lk for lk in root.findall("link") if lk.get("name") == ZEROED)
    mesh = link.find("collision/geometry/mesh")
    (tmp_path / "leg.dae").write_text("<COLLADA/>")
    mesh.set("filename", str(tmp_path / "leg.dae"))
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"), '\nrepair_inertia = "geometry"')
    with pytest.raises(RobotFileError, match=rf"link '{ZEROED}' .* not repaired from its geometry: its collision "
                                             r"geometry is the mesh 'leg.dae', which MuJoCo cannot read\. Fix them"):
        load_robot(str(path))
    for collision in link.findall("collision"):
        link.remove(collision)
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"), '\nrepair_inertia = "geometry"')
    with pytest.raises(RobotFileError, match=rf"link '{ZEROED}' .* not repaired from its geometry: it has no "
                                             r"collision geometry"):
        load_robot(str(path))


def test_a_sole_frame_turned_wrong_is_noted_though_the_legs_level_it(tmp_path):
    """Talos with its left sole frame given by sole_rpy pitched 0.2 rad (its foot is flat with every
    joint at zero) and the knees solved for flat soles: the solve levels the wrong frame, so the
    foot stands tilted and the check passes; robot check notes the frame turned at zero (it passed
    in silence). The right sole, given the same way without the turn, is not noted."""
    text = builtin_files()["talos"].read_text()
    text = text.replace('[legs.left]\nsole = "left_sole_link"', '[legs.left]\nsole_link = "leg_left_6_link"\n'
                        'sole_offset = [0.0, 0.0, -0.107]\nsole_rpy = [0.0, 0.2, 0.0]')
    text = text.replace('[legs.right]\nsole = "right_sole_link"', '[legs.right]\nsole_link = "leg_right_6_link"\n'
                        'sole_offset = [0.0, 0.0, -0.107]')
    text = text.replace('state = "half_sitting"', 'state = "half_sitting"\nknees = ["leg_left_4_joint", '
                        '"leg_right_4_joint"]\nbase_height = 1.0')
    path = tmp_path / "talos.toml"
    path.write_text(text)
    check = run_main("robot", "check", path)
    assert check.returncode == 0, check.stderr
    assert "the left sole frame 'left_sole' is turned 0.20 rad from flat with every joint at zero" in check.stdout
    assert "the right sole frame" not in check.stdout


def test_srdf_joints_the_urdf_lacks_are_named(tmp_path):
    srdf = (example_robot_data_root() / "example-robot-data/robots/talos_data/srdf/talos.srdf").read_text()
    srdf = srdf.replace('<joint name="torso_1_joint" value="0" />',
                        '<joint name="torso_1_joint" value="0" />\n<joint name="waist_yaw_joint" value="0.1" />')
    path = _talos_file(tmp_path, load_robot("talos").urdf.urdf.read_text(), srdf=srdf)
    check = run_main("robot", "check", path)
    assert check.returncode == 0, check.stderr
    assert ("warning: the SRDF state 'half_sitting' sets joint the URDF does not have, ignored: waist_yaw_joint"
            in check.stdout)


def test_a_tilted_posture_is_explained_as_such_and_its_fix_works(tmp_path):
    """An SRDF state whose ankles pitch the soles 0.2 rad: the message says the posture is tilted
    (the sole frame is flat at zero), not to turn the sole frame; solving the legs for flat soles
    (base_height and knees on top of the same state) passes."""
    srdf = (example_robot_data_root() / "example-robot-data/robots/talos_data/srdf/talos.srdf").read_text()
    srdf = srdf.replace('_5_joint" value="-0.448041"', '_5_joint" value="-0.648041"')
    tilted = _talos_file(tmp_path, load_robot("talos").urdf.urdf.read_text(), srdf=srdf)
    check = run_main("robot", "check", tilted)
    assert check.returncode == 2 and len(check.stderr.strip().splitlines()) == 1
    assert "its standing posture is tilted: the left sole 'left_sole_link' is turned 0.20 rad" in check.stderr
    assert "pitch -0.200 rad" in check.stderr and "sole_rpy would turn the sole frame: the wrong fix" in check.stderr
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(tilted.read_text().replace('state = "half_sitting"\n', 'state = "half_sitting"\n'
                     'knees = ["leg_left_4_joint", "leg_right_4_joint"]\nbase_height = 1.0\n'))
    assert run_main("robot", "check", fixed).returncode == 0


def _g1_copy(tmp_path, edit) -> object:
    """G1 as a user's own copy: tmp/urdf/g1.urdf with mesh paths relative to it (../meshes), the
    meshes linked in, the text changed by ``edit``."""
    g1 = load_robot("g1")
    (tmp_path / "urdf").mkdir()
    (tmp_path / "meshes").symlink_to(g1.urdf.urdf.parents[1] / "meshes")
    text = g1.urdf.urdf.read_text().replace("package://example-robot-data/robots/g1_description/", "../")
    (tmp_path / "urdf" / "g1.urdf").write_text(edit(text))
    robot_file = tmp_path / "my_g1.toml"
    robot_file.write_text(builtin_files()["g1"].read_text().replace(
        'package = "g1_description"\nfile = "urdf/g1_29dof_rev_1_0.urdf"', 'path = "urdf/g1.urdf"'))
    return robot_file


def test_relative_mesh_paths_and_an_empty_texture_work_in_mujoco_and_rerun(tmp_path):
    """Rerun refuses the file itself ('missing field `filename`'); walkgen's reading of it works."""
    import rerun as rr

    from walkgen.viz.meshes import load_meshes

    robot_file = _g1_copy(tmp_path, lambda t: t.replace('<material name="dark">',
                                                        '<material name="dark"><texture />', 1))
    assert "<texture />" in (tmp_path / "urdf" / "g1.urdf").read_text()
    with pytest.raises(RuntimeError, match="missing field `filename`"):
        rr.urdf.UrdfTree.from_file_path(tmp_path / "urdf" / "g1.urdf", frame_prefix="x/")
    check = run_main("robot", "check", robot_file)
    assert check.returncode == 0, check.stderr  # MuJoCo reads ../meshes
    meshes = load_meshes(load_robot(str(robot_file)), "world/planned/robot", "planned/")
    assert len(meshes.mesh_paths) >= 30


def test_a_walk_file_reads_its_robot_file_from_its_own_folder(tmp_path):
    (tmp_path / "robots").mkdir()
    (tmp_path / "walks").mkdir()
    (tmp_path / "robots" / "my_g1.toml").write_text(builtin_files()["g1"].read_text())
    (tmp_path / "walks" / "short.toml").write_text('robot = "../robots/my_g1.toml"\nsteps = 2\n')
    out = tmp_path / "out"
    result = run_main("plan", tmp_path / "walks" / "short.toml", "-o", out, "-q")
    assert result.returncode == 0, result.stderr
    meta = json.loads((out / "plan.json").read_text())
    assert meta["robot"]["file"] == str((tmp_path / "robots" / "my_g1.toml").resolve())


def test_walk_keys_of_a_robot_file_are_the_walk_descriptions():
    """The [walk] keys the models layer knows are the planner's walk keys (but robot, footsteps and commands)."""
    import dataclasses

    from walkgen.models.robot_file import WALK_KEYS
    from walkgen.planner import WalkDescription

    fields = {f.name: f.type for f in dataclasses.fields(WalkDescription)}
    assert set(WALK_KEYS) == set(WalkDescription.keys()) - {"robot", "footstep", "command", "duration"}
    assert all(fields[k] == kind.__name__ for k, kind in WALK_KEYS.items())


def test_a_zero_inertia_in_a_urdf_without_collision_geometry_is_not_told_to_repair_from_it(tmp_path):
    """With no <collision> anywhere in the URDF, the advice is the twin repair alone (it offered the
    geometry repair first, which then could only say it found no geometry)."""
    root = ET.fromstring(_zeroed(ZEROED))
    for link in root.findall("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"), extra_urdf="\n")
    with pytest.raises(RobotFileError, match=r"repair_inertia = \"twin\" \(from its mirror twin; the URDF has no "
                                             r"collision geometry for \"geometry\" to repair from\)"):
        load_robot(str(path))


def test_a_leg_of_seven_joints_is_refused_naming_them(tmp_path):
    """A leg with a seventh joint (a shank twist between Talos's left knee and ankle): the planner solves
    six joints from the sole's pose; it was a ValueError of the constraints' count ("40 constraints + 2
    independent coordinates do not match nv = 43"), a traceback on the command line."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    ankle = next(j for j in root.findall("joint") if j.get("name") == "leg_left_5_joint")
    ankle.find("parent").set("link", "leg_left_twist_link")
    link = ET.SubElement(root, "link", name="leg_left_twist_link")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value="0.1")
    ET.SubElement(inertial, "inertia", ixx="1e-4", iyy="1e-4", izz="1e-4", ixy="0", ixz="0", iyz="0")
    _add_revolute(root, "leg_left_twist_4_joint", "leg_left_4_link", "leg_left_twist_link", "0 0 1")
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    from walkgen.planner.api import check_legs

    with pytest.raises(RobotFileError, match=r"the left leg has 7 joints between the base and its sole \(.*"
                                             r"leg_left_twist_4_joint.*the 6 of each leg to plan in \[legs\] planned"):
        check_legs(load_robot(str(path)))  # before any plan
    for command in (("robot", "check", path), ("plan", "--robot", path, "-o", tmp_path / "out")):
        r = run_main(*command)
        assert r.returncode == 2 and "Traceback" not in r.stderr and "7 joints" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("mass, named", [("0", r"bodies that move on a joint of their own with no mass .*: link "
                                                r"'leg_left_3_link' \(joint 'leg_left_3_joint'\); give each"),
                                         ("-6.8", r"a negative mass to link 'leg_left_3_link' \(-6.8 kg\)")])
def test_a_moving_link_without_mass_or_of_negative_mass_is_named(tmp_path, mass, named):
    """MuJoCo refuses a moving body without mass naming none ("must be larger than mjMINVAL"), and the
    planner planned it (validate then failed); a negative mass made the standing state's Newton diverge
    ("residual 1.19e+16"). Both are named when the robot file is read."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    link = next(lk for lk in root.findall("link") if lk.get("name") == ZEROED)
    link.find("inertial/mass").set("value", mass)
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotFileError, match=named):
        load_robot(str(path))


def test_a_posture_past_the_joint_limits_is_refused_before_any_plan(tmp_path):
    """Every plan starts and ends in the posture: a posture past the URDF's limits is refused by robot
    check and by a plan before it solves (a plan of example-robot-data's simple_humanoid refused it
    after its whole solve, advising a change of base height or step that could not help)."""
    import walkgen

    text = builtin_files()["talos"].read_text()
    assert "[posture]" in text
    path = tmp_path / "talos.toml"
    path.write_text(text.replace("[posture]", "[posture]\nangles = { arm_left_4_joint = 0.5 }", 1))
    message = r"standing posture puts joints beyond their URDF limits: arm_left_4_joint by 0\.500; change the posture"
    with pytest.raises(RobotFileError, match=message):
        walkgen.plan(robot=str(path))
    r = run_main("robot", "check", path)
    assert r.returncode == 2 and "arm_left_4_joint by 0.500" in r.stderr, r.stderr


def test_a_continuous_joint_is_named_as_such(tmp_path):
    """A URDF "continuous" joint is one degree of freedom (Pinocchio's unbounded revolute, two
    coordinates): it was refused as "not a 1-DoF joint"; the message now says what it is and the fix."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    wrist = next(j for j in root.findall("joint") if j.get("name") == "arm_left_7_joint")
    wrist.set("type", "continuous")
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotFileError, match=r"joint 'arm_left_7_joint' is continuous .* make it type \"revolute\""):
        load_robot(str(path))


@pytest.mark.parametrize("edit, named", [
    (('sole = "right_sole_link"', 'sole = "left_sole_link"'),
     r"the left and right soles hang from the same joints \(leg_left_1_joint, leg_left_2_joint, leg_left_3_joint "
     r"…\): legs.left and legs.right place their soles \('left_sole_link', 'left_sole_link'\) on the same body"),
    (('knee = "leg_right_4_link"', 'knee = "leg_left_4_link"'),
     r"legs.right.knee = 'leg_left_4_link' is not on the chain of joints from the base to the right sole"),
])
def test_one_foot_or_knee_named_for_both_legs_is_refused_as_such(tmp_path, edit, named):
    """A leg listed twice was refused as "cannot tell which way the robot faces", or "the left sole is
    -0.000 m to the right of the right sole" with the axes given: it is named as what it is."""
    path = tmp_path / "talos.toml"
    path.write_text(builtin_files()["talos"].read_text().replace(*edit, 1))
    with pytest.raises(RobotFileError, match=named):
        load_robot(str(path))


def test_a_leg_whose_axes_cannot_move_its_sole_every_way_is_refused(tmp_path):
    """Talos's left hip roll turned into a second hip pitch: six joints, but one roll axis for the sole's
    roll and its sideways move, so the leg's Jacobian has rank 5. It passed robot check, and the plan's
    standing state stalled, naming no cause (a loop-cut Cassie, "standing state not found, residual 1.72")."""
    from walkgen.planner.api import LEG_DEXTERITY_MIN, check_legs

    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    roll = next(j for j in root.findall("joint") if j.get("name") == "leg_left_2_joint")
    roll.find("axis").set("xyz", "0 1 0")
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotFileError, match=r"the left leg's joints \(leg_left_1_joint, .*\) cannot move its sole "
                                             r"in every direction at the standing posture"):
        check_legs(load_robot(str(path)))
    r = run_main("robot", "check", path)
    assert r.returncode == 2 and "cannot move its sole in every direction" in r.stderr, r.stderr
    check_legs(load_robot("talos"))  # its own legs: about 0.06, far above LEG_DEXTERITY_MIN
    assert LEG_DEXTERITY_MIN < 0.01


@pytest.mark.parametrize("edit, named", [
    (('sole = "left_sole_link"', 'sole = "arm_left_7_link"'),
     r"legs.left.hip = 'leg_left_3_link' is not on the chain of joints from the base to the left sole"),
    (('knee = "leg_left_4_link"', 'knee = "leg_left_2_link"'),
     r"legs.left: the hip 'leg_left_3_link', knee 'leg_left_2_link' and ankle 'leg_left_5_link' are not in that order"),
])
def test_a_leg_whose_links_are_not_on_its_sole_s_chain_is_refused_naming_them(tmp_path, edit, named):
    """A sole on the hand, or the knee above the hip: refused naming the link and the sole's chain (a sole on
    the shin said "posture.base_height = 1 m is higher than the straight-leg standing height 0.836 m", on
    the hand a traceback)."""
    path = tmp_path / "talos.toml"
    path.write_text(builtin_files()["talos"].read_text().replace(*edit, 1))
    with pytest.raises(RobotFileError, match=named):
        load_robot(str(path))


def test_swapped_legs_are_suggested_when_the_soles_come_out_half_a_turn_round(tmp_path):
    """legs.left naming the right leg and legs.right the left: the robot's facing, read off the soles, is
    backwards and every sole frame half a turn round; the message said to give sole_rpy (the wrong fix)."""
    text = builtin_files()["talos"].read_text()
    left, right = text.index("[legs.left]"), text.index("[legs.right]")
    end = text.index("[walk]")
    swapped = (text[:left] + "[legs.left]" + text[right + len("[legs.right]"):end] + "[legs.right]"
               + text[left + len("[legs.left]"):right] + text[end:])
    path = tmp_path / "talos.toml"
    path.write_text(swapped)
    r = run_main("robot", "check", path)
    assert r.returncode == 2 and "legs.left and legs.right may be swapped" in r.stderr, r.stderr


def test_a_urdf_with_a_closed_loop_is_refused_as_such(tmp_path):
    """A link that is the child of two joints (a rod closing a loop, as Cassie's Achilles rods): refused
    as a loop walkgen cannot model (Pinocchio said "Model does not have any body named ...")."""
    root = ET.parse(load_robot("talos").urdf.urdf).getroot()
    _add_revolute(root, "leg_left_rod_joint", "base_link", "leg_left_4_link", "0 1 0")
    path = _talos_file(tmp_path, ET.tostring(root, encoding="unicode"))
    with pytest.raises(RobotFileError, match=r"is not a tree: link 'leg_left_4_link' is the child of the joints "
                                             r"'leg_left_4_joint', 'leg_left_rod_joint', which closes a kinematic"):
        load_robot(str(path))
