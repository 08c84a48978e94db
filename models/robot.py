"""A robot as the planner sees it: a Pinocchio model plus the names that give it meaning.

The planner's core is written against :class:`Robot` only, so the same DAE solver serves the
planar paper biped and a 3D humanoid: what differs is which frames are constrained,
which coordinates are independent and how many ZMP rows there are.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from walkgen.models.description import SIDES
from walkgen.models.root import Root
from walkgen.models.sensors import GENERIC_SENSORS, SensorModels


@dataclass(frozen=True)
class Robot:
    """Everything the planner needs to know about a robot.

    A robot whose ``root`` is planar (:data:`walkgen.models.root.PLANAR`) moves in the x-z plane:
    its feet are constrained in (x, z, pitch), the base in (z, pitch), the independent coordinate
    is ``base_x`` and there is one ZMP row (x).
    """

    name: str
    model: pin.Model
    root: Root  #: :class:`~walkgen.models.root.Root`: free flyer or planar (x-z-pitch)
    base_frame: str  #: frame at the base (the paper's body 1 reference point)
    sole_frames: dict  #: side -> frame at the centre of the sole
    hip_frames: dict  #: side -> frame at the hip (for the reach check)
    ankle_frames: dict  #: side -> frame at the ankle
    leg_reach: float  #: largest hip-ankle distance [m]
    sole_length: float  #: [m] along the foot's x
    sole_width: float  #: [m] along the foot's y
    coordinate_names: tuple  #: names of the plan.csv columns for q, in q order
    q_neutral: np.ndarray = field(repr=False)  #: a standing posture, the solvers' starting guess
    foot_lateral: dict = field(default_factory=lambda: {s: 0.0 for s in SIDES})  #: side -> y [m]
    posture_joints: tuple = ()  #: joints held at ``q_neutral`` (not used for walking)
    walk_defaults: dict = field(default_factory=dict)  #: walk-description defaults for this robot
    #: the robot file's ``[walk]`` bounds on velocity commands (:data:`walkgen.planner.commands.LIMIT_KEYS`)
    command_limits: dict = field(default_factory=dict)
    source: str = ""  #: where the model comes from
    knee_frames: dict = field(default_factory=dict)  #: side -> frame at the knee (for the reach)
    planned_joints: tuple = ()  #: joints the planner moves (the legs); the rest are ``posture_joints``
    urdf: object = None  #: :class:`~walkgen.models.robot_file.UrdfSource` of a robot built from a URDF
    replay: object = None  #: :class:`~walkgen.models.robot_file.ReplaySettings` of the MuJoCo replay
    file: str | None = None  #: the robot file (TOML) it was read from
    file_sha256: str | None = None  #: SHA-256 of that file
    #: side -> :class:`~walkgen.models.conventions.KneeFlexion`: which way each knee flexes
    knees: dict = field(default_factory=dict)
    #: :class:`~walkgen.models.conventions.RobotAxes` of a robot read from a URDF: the robot's
    #: forward, left and up in its base link's frame (``base_frame`` carries them)
    axes: object = None
    notes: tuple = ()  #: what reading the robot found and changed (warnings, repairs), for ``robot check``
    #: its sensors (the robot file's ``[sensors]``; the paper biped's: :data:`~walkgen.models.sensors.GENERIC_SENSORS`)
    sensors: SensorModels = GENERIC_SENSORS

    def identity(self) -> dict:
        """What ``plan.json`` records about the robot: name, file and the file's SHA-256 (checked when
        the plan is read back), and the URDF with its SHA-256 (recorded only)."""
        out = {"name": self.name, "file": self.file, "sha256": self.file_sha256}
        if self.urdf is not None:
            out["urdf"] = str(self.urdf.urdf)
            out["urdf_sha256"] = hashlib.sha256(self.urdf.urdf.read_bytes()).hexdigest()
        return out

    @property
    def planar(self) -> bool:
        """Moves in the x-z plane only (its root is planar)."""
        return self.root.planar

    @property
    def label(self) -> str:
        """How messages name the robot: ``'talos' (/path/to/talos.toml)``, or its name alone."""
        return f"{self.name!r} ({self.file})" if self.file else repr(self.name)

    @property
    def total_mass(self) -> float:  # [kg]
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise KeyError(f"robot {self.name!r} has no frame {name!r}")
        return self.model.getFrameId(name)

    def joints_beyond_limits(self, q: np.ndarray) -> dict:
        """joint -> how far [rad or m] configurations ``q`` (T, nq) go beyond its position limits
        (the URDF's; MuJoCo enforces them), for the joints that do; finite limits only."""
        q = np.atleast_2d(q)
        out = {}
        for j in range(1 + self.root.n_joints, self.model.njoints):
            i = self.model.joints[j].idx_q
            lo, hi = float(self.model.lowerPositionLimit[i]), float(self.model.upperPositionLimit[i])
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and hi - lo < 1e3):
                continue
            excess = max(lo - float(q[:, i].min()), float(q[:, i].max()) - hi)
            if excess > 0:
                out[self.model.names[j]] = excess
        return out

    def joint_names(self) -> list[str]:
        return list(self.model.names[1:])

