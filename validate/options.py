"""Settings of the validation replay (:class:`ReplayOptions`), with their defaults.

The measurements behind each default (armature, gains, timestep, contact) are in the
repository's ``docs/notes/replay-settings.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from walkgen.models.mjcf import ContactParams
from walkgen.errors import ConfigError

#: [N m/rad] joint stiffness of the PD servo (every leg joint).
DEFAULT_KP = 1000.0
#: [N m s/rad] joint damping of the PD servo (every leg joint).
DEFAULT_KD = 30.0
#: [s] simulated time after the plan's last sample, holding its last posture.
DEFAULT_SETTLE = 1.0
#: [kg m^2] armature (reflected rotor inertia) of each leg joint in the MuJoCo model.
DEFAULT_ARMATURE = 0.05


@dataclass(frozen=True)
class ReplayOptions:
    """How a plan is replayed in MuJoCo and when the robot is said to have fallen.

    ``kp``, ``kd``, ``settle``, ``armature`` and ``robot`` may be None, meaning the default
    (the command line passes None when a flag is absent); use :meth:`resolved` for the values
    in force. The gains' and armature's defaults depend on the robot: the paper biped has
    :data:`DEFAULT_KP`, :data:`DEFAULT_KD` at every leg joint and :data:`DEFAULT_ARMATURE`;
    Talos has per-joint gains (:mod:`walkgen.validation.robots`, kept None here and written out with the
    result) and :data:`walkgen.validation.robots.TALOS_ARMATURE`. A number given for ``kp`` or ``kd``
    applies to every actuated joint.
    """

    feedforward: bool = True  #: add the planned motion's joint torques to the PD servo
    kp: float | None = None  #: [N m/rad] PD stiffness; None: the robot's default
    kd: float | None = None  #: [N m s/rad] PD damping; None: the robot's default
    settle: float | None = None  #: [s] time simulated after the plan; None: DEFAULT_SETTLE
    timestep: float = 0.001  #: [s] largest simulation step; the step used divides the plan period
    armature: float | None = None  #: [kg m^2] rotor inertia at each leg joint; None: the robot's default
    contact: ContactParams = field(default_factory=ContactParams)
    robot: str | None = None  #: registered robot the plan was made for; None: detected from the plan's columns
    contact_height: float = 1e-5  #: [m] a planned sole lower than this is on the ground
    fall_drop: float = 0.15  #: [m] fall when the base is this far below its planned height
    fall_pitch: float = 0.5  #: [rad] fall when the trunk pitch is this far from the plan's
    fall_roll: float = 0.5  #: [rad] fall when the trunk roll is this far from the plan's (3D robots)
    after_fall: float = 0.5  #: [s] keep simulating this long after a fall (for the recording)
    cop_window: float = 0.005  #: [s] least width of the force-plate window a CoP sample averages over

    def __post_init__(self) -> None:
        for key in ("kp", "kd", "settle"):
            value = getattr(self, key)
            if value is not None and not (value >= 0 and value < float("inf")):
                raise ConfigError(f"replay option {key!r} must be a non-negative number, got {value!r}")
        if self.armature is not None and not self.armature >= 0:
            raise ConfigError(f"replay option 'armature' must not be negative [kg m^2], got {self.armature!r}")
        for key in ("timestep", "contact_height", "fall_drop", "fall_pitch", "fall_roll", "cop_window"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"replay option {key!r} must be positive, got {getattr(self, key)!r}")
        if not self.after_fall >= 0:
            raise ConfigError(f"replay option 'after_fall' must not be negative [s], got {self.after_fall!r}")

    def resolved(self) -> "ReplayOptions":
        """A copy with every robot-independent None replaced by its default, and, once ``robot``
        is known, the robot's defaults too (Talos keeps ``kp``, ``kd`` None: per-joint gains)."""
        from dataclasses import replace

        out = replace(self, settle=DEFAULT_SETTLE if self.settle is None else float(self.settle))
        if self.robot is None:
            return out
        from walkgen.validation.robots import replay_robot_class

        cls = replay_robot_class(self.robot)
        return replace(out, kp=cls.default_kp if self.kp is None else float(self.kp),
                       kd=cls.default_kd if self.kd is None else float(self.kd),
                       armature=cls.default_armature if self.armature is None else float(self.armature))

    def to_dict(self) -> dict:
        return asdict(self.resolved())
