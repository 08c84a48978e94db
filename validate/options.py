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

The gains, armature and contact parameters of each robot are in its description (the robot
file's ``[replay]`` table, ``docs/robots.md``; the paper biped's in :mod:`walkgen.models.paper_biped`);
the options here override them. Why Talos's are what they are (90 kg, URDF effort limits
100-300 N m at the legs; ``scripts/bench_talos.py``):

* Gains per joint from the URDF effort limits, ``kp = effort / 0.05 rad`` and ``kd = 0.05 s x kp``
  (``models/robots/talos.toml``): legs 2000-6000 N m/rad, torso 1560, arms
  20-900, head 80-160. The stance ankle must be stiff against the robot's toppling stiffness
  m g h ~ 650 N m/rad (88 kg, 0.75 m above the ankle): at ``effort / 0.1 rad`` (ankle roll
  1000 N m/rad) the lateral sway grows step after step (CoP y 50 mm RMS). The whole-body sway on
  the stance leg is a ~1 Hz mode, near the step frequency, that damping on the joints' own inertia
  (kd = 2 sqrt(kp M_jj)) leaves undamped (damping ratio < 0.01): the CoP error then depends
  erratically on kp (4-30 mm RMS between 0.03 and 0.1 rad). A derivative time of 0.05 s damps
  it; 0.15 s and more make the landing leg rigid and the touch-down shows in the CoP. The walks
  replay with CoP errors of 2-7 mm RMS in x and y for saturation errors 0.04-0.07 rad and
  derivative times 0.03-0.1 s. Without the feed-forward the robot still walks at these gains but
  the CoP misses the plan by 9 cm RMS.
* Armature 0.05 kg m^2 at each leg joint, for the reason given above: the Talos foot hangs on
  its ankle with 0.01 kg m^2 (roll) and 0.03 kg m^2 (pitch), so its rotation in the 5 ms soft
  contact is about 0.01 / 0.005^2 = 400 N m/rad stiff, less than the toppling stiffness; with
  ``armature=0`` the stance foot rocks (slip 7 mm, CoP 9 mm RMS), from 0.05 kg m^2 up it does not
  (0.1 and 0.2 give the same figures). Posture joints (torso, arms, head) have none: their URDF
  damping and friction loss (MuJoCo imports both) stay.
* The friction coefficient (0.5-1.0) and condim (3, 4) change nothing that shows.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from walkgen.models.mjcf import ContactParams
from walkgen.models.paper_biped import DEFAULT_ARMATURE, DEFAULT_KD, DEFAULT_KP  # noqa: F401 (re-exported)
from walkgen.errors import ConfigError

#: [s] simulated time after the plan's last sample, holding its last posture.
DEFAULT_SETTLE = 1.0


@dataclass(frozen=True)
class ReplayOptions:
    """How a plan is replayed in MuJoCo and when the robot is said to have fallen.

    ``kp``, ``kd``, ``settle``, ``armature``, ``contact`` and ``robot`` may be None, meaning the
    default (the command line passes None when a flag is absent); use :meth:`resolved` for the
    values in force. The gains', armature's and contact's defaults are the robot's
    (``robot.replay``): gains per joint group (kept None here and written out with the result),
    its armature and its contact parameters. A number given for ``kp`` or ``kd`` applies to every
    actuated joint.
    """

    feedforward: bool = True  #: add the planned motion's joint torques to the PD servo
    kp: float | None = None  #: [N m/rad] PD stiffness; None: the robot's default
    kd: float | None = None  #: [N m s/rad] PD damping; None: the robot's default
    settle: float | None = None  #: [s] time simulated after the plan; None: DEFAULT_SETTLE
    timestep: float = 0.001  #: [s] largest simulation step; the step used divides the plan period
    armature: float | None = None  #: [kg m^2] rotor inertia at each leg joint; None: the robot's default
    contact: ContactParams | None = None  #: None: the robot's (``[replay.contact]``), else ContactParams()
    robot: str | None = None  #: robot name or file; None: the one the plan's plan.json names
    contact_height: float = 1e-5  #: [m] a planned sole lower than this is on the ground
    fall_drop: float = 0.15  #: [m] fall when the base is this far below its planned height
    fall_pitch: float = 0.5  #: [rad] fall when the trunk pitch is this far from the plan's
    fall_roll: float = 0.5  #: [rad] fall when the trunk roll is this far from the plan's (3D robots)
    after_fall: float = 0.5  #: [s] keep simulating this long after a fall (for the recording)

    def __post_init__(self) -> None:
        for key in ("kp", "kd", "settle"):
            value = getattr(self, key)
            if value is not None and not (value >= 0 and value < float("inf")):
                raise ConfigError(f"replay option {key!r} must be a non-negative number, got {value!r}")
        if self.armature is not None and not self.armature >= 0:
            raise ConfigError(f"replay option 'armature' must not be negative [kg m^2], got {self.armature!r}")
        for key in ("timestep", "contact_height", "fall_drop", "fall_pitch", "fall_roll"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"replay option {key!r} must be positive, got {getattr(self, key)!r}")
        if not self.after_fall >= 0:
            raise ConfigError(f"replay option 'after_fall' must not be negative [s], got {self.after_fall!r}")

    def resolved(self, robot=None) -> "ReplayOptions":
        """A copy with every robot-independent None replaced by its default, and, once the robot
        is known (``robot``, a :class:`~walkgen.models.robot.Robot`, or ``self.robot``), the
        robot's armature and contact parameters too (``kp``, ``kd`` stay None: the robot's gains
        per joint group)."""
        from dataclasses import replace

        out = replace(self, settle=DEFAULT_SETTLE if self.settle is None else float(self.settle))
        if robot is None and (self.robot is None or (self.armature is not None and self.contact is not None)):
            return out if out.contact is not None else replace(out, contact=ContactParams())  # nothing to look up
        if robot is None:
            from walkgen.models.registry import load_robot

            robot = load_robot(self.robot)
        out = replace(out, robot=robot.name)
        settings = robot.replay
        contact = self.contact if self.contact is not None else ContactParams(**settings.contact)
        return replace(out, contact=contact,
                       kp=None if self.kp is None else float(self.kp), kd=None if self.kd is None else float(self.kd),
                       armature=settings.armature if self.armature is None else float(self.armature))

    def to_dict(self, robot=None) -> dict:
        return asdict(self.resolved(robot))
