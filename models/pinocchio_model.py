"""Pinocchio model of a :class:`~walkgen.models.description.PlanarBiped`.

The root is a chain PX -> PZ -> RY (``base_x``, ``base_z``, ``base_pitch``) with massless
intermediate bodies, not a composite joint: Pinocchio's time-variation terms (``dAg v``,
frame Jacobian derivatives) are wrong for a composite root (``docs/library-notes.md``), and
``tests/test_derivatives.py`` checks them against finite differences.

Joint placement of the trunk joint is the trunk's centre of mass, so ``q[:3]`` is the paper's
(x1, y1, theta1). Every joint is a revolute about +y; with q = 0 the legs hang straight down.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from walkgen.models.description import SIDE_PREFIX, SIDES, Link, PlanarBiped

#: Order of the configuration vector, which is also the order of the plan.csv columns.
PLANAR_COORDINATES = (
    "base_x", "base_z", "base_pitch",
    "l_hip", "l_knee", "l_ankle",
    "r_hip", "r_knee", "r_ankle",
)


def _link_inertia(link: Link, com_z: float) -> pin.Inertia:
    """Inertia of a link with its centre of mass ``com_z`` below its joint; isotropic rotational part."""
    return pin.Inertia(link.mass, np.array([0.0, 0.0, com_z]), np.eye(3) * link.inertia)


def build_planar_model(desc: PlanarBiped) -> pin.Model:
    """Build the planar biped: 9 coordinates in :data:`PLANAR_COORDINATES` order.

    Frames: ``base`` (trunk centre of mass), ``<side>_hip``, ``<side>_knee``, ``<side>_ankle``
    (joint frames) and ``<side>_sole`` (centre of the sole, ``foot.length`` below the ankle).
    """
    model = pin.Model()
    model.name = desc.name
    identity = pin.SE3.Identity()
    parent = 0
    for name, joint in (("base_x", pin.JointModelPX()), ("base_z", pin.JointModelPZ()),
                        ("base_pitch", pin.JointModelRY())):
        parent = model.addJoint(parent, joint, identity, name)
    trunk = parent
    model.appendBodyToJoint(trunk, _link_inertia(desc.trunk, 0.0), identity)
    model.addFrame(pin.Frame("base", trunk, 0, identity, pin.FrameType.OP_FRAME))

    def below(dz: float) -> pin.SE3:
        return pin.SE3(np.eye(3), np.array([0.0, 0.0, -dz]))

    for side in SIDES:
        p = SIDE_PREFIX[side]
        hip = model.addJoint(trunk, pin.JointModelRY(), below(desc.hip_below_base), f"{p}_hip")
        model.appendBodyToJoint(hip, _link_inertia(desc.thigh, -desc.thigh.length / 2), identity)
        knee = model.addJoint(hip, pin.JointModelRY(), below(desc.thigh.length), f"{p}_knee")
        model.appendBodyToJoint(knee, _link_inertia(desc.shank, -desc.shank.length / 2), identity)
        ankle = model.addJoint(knee, pin.JointModelRY(), below(desc.shank.length), f"{p}_ankle")
        model.appendBodyToJoint(ankle, _link_inertia(desc.foot, -desc.foot.length / 2), identity)
        for joint_id, label in ((hip, "hip"), (knee, "knee"), (ankle, "ankle")):
            model.addFrame(pin.Frame(f"{side}_{label}", joint_id, 0, identity, pin.FrameType.OP_FRAME))
        model.addFrame(pin.Frame(f"{side}_sole", ankle, 0, below(desc.foot.length), pin.FrameType.OP_FRAME))
    names = tuple(model.names[1:])
    if names != PLANAR_COORDINATES:  # a programming error, not user input
        raise RuntimeError(f"joint order {names} differs from {PLANAR_COORDINATES}")
    return model
