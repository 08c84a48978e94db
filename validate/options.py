"""Settings of the validation replay, with their documented defaults.

Why these defaults (the sweeps behind them are in ``scripts/bench_validate.py`` and its output):

* The paper's links all have 1e-4 kg m^2 of rotational inertia, so a foot hangs on its ankle
  with 2e-3 kg m^2. MuJoCo's soft contact is specified by a time constant, i.e. in acceleration
  units: its stiffness in any direction is the effective inertia of that direction divided by
  the time constant squared. A foot that light can roll on the floor almost freely (roughly
  I / timeconst^2 = 2e-3 / 0.005^2 = 80 N m/rad, less than the robot's toppling stiffness
  m g h = 150 N m/rad), corners lose contact in a step and the stance foot rocks. An ``armature`` of
  0.05 kg m^2 at each leg joint (the reflected rotor inertia of a geared joint motor, e.g.
  5e-6 kg m^2 behind a 100:1 gear) makes the foot's rotation 25 times heavier in the contact
  solve and keeps an implicit PD at a 1 ms step stable. Armature enters each joint's own row of
  the mass matrix only: the ground reaction and the ZMP of every motion are unchanged
  (``tests/test_mjcf.py``), and the feed-forward includes its torques. ``armature=0`` replays
  the description's robot exactly; it walks only at some gains (``scripts/bench_validate.py``).
* ``kp = 1000 N m/rad``, ``kd = 30 N m s/rad``: with the feed-forward the servo only corrects
  errors of a few mrad (peak torques stay those of the plan, 80-90 N m); the walks replay for
  kp from 600 to 2000 and kd from 10 to 30 at this armature and friction. Without the
  feed-forward the same gains let the robot fall; PD alone needs kp ~ 1e4 to walk at all.
* Timestep 1 ms, ``implicitfast``, elliptic cones, contact time constant 5 ms: the setting
  checked on this machine (API notes), 10-40 times faster than real time here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from models.mjcf import ContactParams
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

    ``kp``, ``kd`` and ``settle`` may be None, meaning :data:`DEFAULT_KP`, :data:`DEFAULT_KD`,
    :data:`DEFAULT_SETTLE` (the command line passes None when a flag is absent); use
    :meth:`resolved` for the values in force.
    """

    feedforward: bool = True  #: add the planned motion's joint torques to the PD servo
    kp: float | None = None  #: [N m/rad] PD stiffness; None: DEFAULT_KP
    kd: float | None = None  #: [N m s/rad] PD damping; None: DEFAULT_KD
    settle: float | None = None  #: [s] time simulated after the plan; None: DEFAULT_SETTLE
    timestep: float = 0.001  #: [s] largest simulation step; the step used divides the plan period
    armature: float = DEFAULT_ARMATURE  #: [kg m^2] rotor inertia reflected at each leg joint
    contact: ContactParams = field(default_factory=ContactParams)
    robot: str = "paper_biped"  #: registered robot the plan was made for
    contact_height: float = 1e-5  #: [m] a planned sole lower than this is on the ground
    fall_drop: float = 0.15  #: [m] fall when the base is this far below its planned height
    fall_pitch: float = 0.5  #: [rad] fall when the trunk pitch is this far from the plan's
    after_fall: float = 0.5  #: [s] keep simulating this long after a fall (for the recording)

    def __post_init__(self) -> None:
        for key in ("kp", "kd", "settle"):
            value = getattr(self, key)
            if value is not None and not (value >= 0 and value < float("inf")):
                raise ConfigError(f"replay option {key!r} must be a non-negative number, got {value!r}")
        if not self.armature >= 0:
            raise ConfigError(f"replay option 'armature' must not be negative [kg m^2], got {self.armature!r}")
        for key in ("timestep", "contact_height", "fall_drop", "fall_pitch"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"replay option {key!r} must be positive, got {getattr(self, key)!r}")
        if not self.after_fall >= 0:
            raise ConfigError(f"replay option 'after_fall' must not be negative [s], got {self.after_fall!r}")

    def resolved(self) -> "ReplayOptions":
        """A copy with every None replaced by its default."""
        from dataclasses import replace

        return replace(self, kp=DEFAULT_KP if self.kp is None else float(self.kp),
                       kd=DEFAULT_KD if self.kd is None else float(self.kd),
                       settle=DEFAULT_SETTLE if self.settle is None else float(self.settle))

    def to_dict(self) -> dict:
        return asdict(self.resolved())
