"""PAL Robotics' Talos (``talos_reduced.urdf`` from example-robot-data), a 3D humanoid.

Why Talos rather than the Unitree G1: its URDF ships sole frames (``left_sole_link``,
``right_sole_link``) and its SRDF a standing posture (``half_sitting``), so nothing about the
feet or the posture has to be invented; and at 90 kg with 6-joint legs it is a humanoid of the
HRP-2 class that ZMP walking was developed on. Both load with a free-flyer root.

Numbers here are read from those files at load time, never retyped: masses, inertias and
kinematics from the URDF, the standing posture from the SRDF, the sole size from the
``talos_reduced_box.urdf`` foot collision box (0.21 m x 0.13 m).
"""

from __future__ import annotations

import importlib.metadata
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from walkgen.models.robot import Robot

#: plan.csv names of the free-flyer coordinates (Pinocchio order: position, quaternion xyzw).
SPATIAL_BASE = ("base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw")
LEG_JOINTS = tuple(f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7))
SOLE_SIZE = (0.21, 0.13)  #: [m], the foot collision box of talos_reduced_box.urdf


def data_root() -> Path:
    """Where example-robot-data's files are (it ships data only, no Python loader)."""
    prefix = Path(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix"))
    return prefix / "share"


def talos_files() -> dict:
    root = data_root() / "example-robot-data" / "robots" / "talos_data"
    return {"urdf": root / "robots" / "talos_reduced.urdf", "srdf": root / "srdf" / "talos.srdf",
            "package_dir": data_root()}


@lru_cache(maxsize=None)
def talos_robot() -> Robot:
    files = talos_files()
    model = pin.buildModelFromUrdf(str(files["urdf"]), pin.JointModelFreeFlyer())
    model.name = "talos"
    pin.loadReferenceConfigurations(model, str(files["srdf"]), False)
    q0 = model.referenceConfigurations["half_sitting"].copy()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)

    def pos(frame: str) -> np.ndarray:
        return data.oMf[model.getFrameId(frame)].translation.copy()

    hip, knee, ankle = pos("leg_left_3_link"), pos("leg_left_4_link"), pos("leg_left_5_link")
    reach = float(np.linalg.norm(hip - knee) + np.linalg.norm(knee - ankle))
    joints = tuple(model.names[2:])
    posture = tuple(j for j in joints if j not in LEG_JOINTS)
    lateral = {side: float(pos(f"{side}_sole_link")[1]) for side in ("left", "right")}
    return Robot(
        name="talos",
        model=model,
        planar=False,
        base_frame="base_link",
        sole_frames={"left": "left_sole_link", "right": "right_sole_link"},
        hip_frames={"left": "leg_left_3_link", "right": "leg_right_3_link"},
        ankle_frames={"left": "leg_left_5_link", "right": "leg_right_5_link"},
        leg_reach=reach,
        sole_length=SOLE_SIZE[0],
        sole_width=SOLE_SIZE[1],
        coordinate_names=(*SPATIAL_BASE, *joints),
        q_neutral=q0,
        foot_lateral=lateral,
        posture_joints=posture,
        # Standing 1.5 s at each end: Talos's pendulum is slower (w = 3.3/s against the paper
        # biped's 4.6/s), so the plan's lean into the first step, ~e^(-w T_stand), needs longer to
        # fade: 1.5 s leaves the centre of mass 0.5 mm off the ZMP at t = 0.
        walk_defaults={"base_height": round(float(q0[2]) - 0.02, 3), "step_length": 0.2, "steps": 6,
                       "single_support": 0.8, "double_support": 0.2, "stand_before": 1.5, "stand_after": 1.5},
        source=f"example-robot-data {importlib.metadata.version('example-robot-data')}: "
               f"talos_reduced.urdf, talos.srdf (half_sitting)",
    )
