"""Settings of the validation replay (:class:`ReplayOptions`), with their defaults.

The measurements behind each default (armature, gains, timestep, contact) are in the
repository's ``docs/notes/replay-settings.md``. The gains, armature and contact parameters of each
robot are in its description (the robot file's ``[replay]`` table, ``docs/robots.md``; the paper
biped's in ``models/robots/paper_biped.toml`` too); the options here override them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from walkgen.errors import ConfigError
from walkgen.inputs import finite_number
from walkgen.models.registry import load_robot
from walkgen.models.robot import Robot
from walkgen.models.urdf_mujoco import ContactParams
from walkgen.validation.stabilizer import StabilizerGains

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
    robot: str | Robot | None = None  #: robot name or file (or a Robot); None: the one the plan's plan.json names
    contact_height: float = 1e-5  #: [m] a planned sole lower than this is on the ground
    fall_drop: float = 0.15  #: [m] fall when the base is this far below its planned height
    fall_pitch: float = 0.5  #: [rad] fall when the trunk pitch is this far from the plan's
    fall_roll: float = 0.5  #: [rad] fall when the trunk roll is this far from the plan's (3D robots)
    after_fall: float = 0.5  #: [s] keep simulating this long after a fall (for the recording)
    cop_window: float = 0.005  #: [s] least width of the force-plate window a CoP sample averages over
    #: run the walking stabilizer (:mod:`walkgen.validation.stabilizer`): True: with the robot's gains
    #: (its ``[replay.stabilizer]``, else the defaults); a dict: those gains over the robot's;
    #: :class:`~walkgen.validation.stabilizer.StabilizerGains`: exactly these. None or False: open loop
    stabilizer: StabilizerGains | dict | bool | None = None
    #: saturate every actuator at its effort limit (the robot file's ``effort`` or the URDF's; the
    #: paper biped's :data:`~walkgen.models.paper_biped.DEFAULT_EFFORT`), as real drives do.
    #: None (default): the joints that have a limit; True: every actuated joint, refused if one has
    #: none; False: unlimited actuators (for studies)
    torque_limits: bool | None = None
    #: replan the walk in the loop (:mod:`walkgen.validation.replanning`): at each planned touchdown
    #: and when the DCM leaves its band, from the robot's state, in a receding horizon. Needs the
    #: stabilizer (refused without it: the stabilizer tracks each new plan and holds the robot
    #: while a replan computes)
    replan: bool = False
    #: [s] simulated time a replan takes before its plan takes effect; None: the default,
    #: :data:`walkgen.validation.replanning.DEFAULT_REPLAN_BUDGET` (only with ``replan``)
    replan_budget: float | None = None
    #: where the replanner's state comes from (:data:`walkgen.validation.replanning.STATE_SOURCES`);
    #: None: the default (only with ``replan``)
    replan_state: str | None = None
    #: a velocity command schedule the plan did not know, followed in the loop
    #: (:mod:`walkgen.validation.commanded`: the remaining footsteps regenerated at the next
    #: touchdown after each command): a command file path, a table ``{command = [...], duration =
    #: ...}``, a list of command tables or a CommandSchedule, kept in the canonical form of
    #: :func:`~walkgen.validation.commanded.commands_option`. Only with ``replan``
    commands: object = None

    def __post_init__(self) -> None:
        stab = self.stabilizer
        if stab is False:
            object.__setattr__(self, "stabilizer", None)
        elif isinstance(stab, dict):
            StabilizerGains.from_dict(stab)  # names and ranges, before any work
        elif stab is not None and stab is not True and not isinstance(stab, StabilizerGains):
            raise ConfigError(f"replay option 'stabilizer' must be true, false, a table of gains or "
                              f"StabilizerGains, got {stab!r}")
        number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)  # noqa: E731
        for key in ("kp", "kd", "settle", "armature"):
            value = getattr(self, key)
            if value is not None and not number(value):
                raise ConfigError(f"replay option {key!r} must be a number or None, got {value!r}")
        for key in ("timestep", "contact_height", "fall_drop", "fall_pitch", "fall_roll", "cop_window", "after_fall"):
            if not number(getattr(self, key)):
                raise ConfigError(f"replay option {key!r} must be a number, got {getattr(self, key)!r}")
        if not isinstance(self.feedforward, bool):
            raise ConfigError(f"replay option 'feedforward' must be true or false, got {self.feedforward!r}")
        if self.robot is not None and not isinstance(self.robot, (str, Robot)):
            raise ConfigError(f"replay option 'robot' must be a robot name or file (or a Robot), got "
                              f"{type(self.robot).__name__} {self.robot!r}")
        if self.contact is not None and not isinstance(self.contact, ContactParams):
            raise ConfigError(f"replay option 'contact' must be ContactParams or None, got {self.contact!r}")
        for key in ("kp", "kd", "settle"):
            value = getattr(self, key)
            if value is not None and not (finite_number(value) and value >= 0):
                raise ConfigError(f"replay option {key!r} must be a non-negative number, got {value!r}")
        if not (self.torque_limits is None or isinstance(self.torque_limits, bool)):  # (`in` of an array: ValueError)
            raise ConfigError(f"replay option 'torque_limits' must be true, false or None (the robot's limits), "
                              f"got {self.torque_limits!r}")
        if self.armature is not None and not (finite_number(self.armature) and self.armature >= 0):
            raise ConfigError(f"replay option 'armature' must be a finite number >= 0 [kg m^2], got {self.armature!r}")
        for key in ("timestep", "contact_height", "fall_drop", "fall_pitch", "fall_roll", "cop_window"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"replay option {key!r} must be positive, got {getattr(self, key)!r}")
        for key in ("timestep", "cop_window", "after_fall"):  # counted in simulation steps: a finite time
            if not finite_number(getattr(self, key)):
                raise ConfigError(f"replay option {key!r} must be a finite time [s], got {getattr(self, key)!r}")
        if not self.after_fall >= 0:
            raise ConfigError(f"replay option 'after_fall' must not be negative [s], got {self.after_fall!r}")
        self._check_replan()

    def _check_replan(self) -> None:
        # here, not at the top: an import cycle (validation.replanning -> validation -> validation.options)
        from walkgen.validation.replanning import STATE_SOURCES

        if not isinstance(self.replan, bool):
            raise ConfigError(f"replay option 'replan' must be true or false, got {self.replan!r}")
        if self.commands is not None:
            # here, not at the top: an import cycle (validation -> validation.options)
            from walkgen.validation.commanded import commands_option

            object.__setattr__(self, "commands", commands_option(self.commands))
        if not self.replan:
            for key in ("replan_budget", "replan_state", "commands"):
                if getattr(self, key) is not None:
                    shown = "given" if key == "commands" else f"= {getattr(self, key)!r}"
                    raise ConfigError(f"replay option {key!r} {shown} acts only when the loop "
                                      f"replans: give replan = true too, or leave {key!r} out")
            return
        if self.stabilizer is None:
            raise ConfigError("replay option 'replan' needs the stabilizer: each replanned walk is tracked by "
                              "it, and it holds the robot while a replan computes; give stabilizer = true too")
        budget = self.replan_budget
        if budget is not None and not (finite_number(budget) and budget >= 0):
            raise ConfigError(f"replay option 'replan_budget' must be a non-negative number of seconds, got {budget!r}")
        if self.replan_state is not None and not (isinstance(self.replan_state, str)
                                                  and self.replan_state in STATE_SOURCES):
            raise ConfigError(f"replay option 'replan_state' must be one of {', '.join(STATE_SOURCES)}, "
                              f"got {self.replan_state!r}")

    def resolved(self, robot=None) -> ReplayOptions:
        """A copy with every robot-independent None replaced by its default, and, once the robot
        is known (``robot``, a :class:`~walkgen.models.robot.Robot`, or ``self.robot``), the
        robot's armature and contact parameters too (``kp``, ``kd`` stay None: the robot's gains
        per joint group)."""
        out = replace(self, settle=DEFAULT_SETTLE if self.settle is None else float(self.settle))
        if self.replan:
            # here, not at the top: an import cycle (validation.replanning -> validation -> validation.options)
            from walkgen.validation.replanning import DEFAULT_REPLAN_BUDGET, DEFAULT_STATE_SOURCE

            out = replace(out, replan_budget=float(DEFAULT_REPLAN_BUDGET if self.replan_budget is None
                                                   else self.replan_budget),
                          replan_state=self.replan_state or DEFAULT_STATE_SOURCE)
        if robot is None and (self.robot is None or (self.armature is not None and self.contact is not None
                                                     and not isinstance(self.stabilizer, (bool, dict)))):
            if isinstance(out.stabilizer, (bool, dict)):  # no robot to take gains from: the defaults
                out = replace(out, stabilizer=stabilizer_gains({}, out.stabilizer))
            return out if out.contact is not None else replace(out, contact=ContactParams())  # nothing to look up
        if robot is None:
            robot = load_robot(self.robot)
        out = replace(out, robot=robot.name)
        settings = robot.replay
        contact = self.contact if self.contact is not None else ContactParams(**settings.contact)
        if isinstance(out.stabilizer, (bool, dict)):
            out = replace(out, stabilizer=stabilizer_gains(settings.stabilizer, out.stabilizer, robot.label))
        return replace(out, contact=contact,
                       kp=None if self.kp is None else float(self.kp), kd=None if self.kd is None else float(self.kd),
                       armature=settings.armature if self.armature is None else float(self.armature))

    def to_dict(self, robot=None) -> dict:
        return asdict(self.resolved(robot))


def simulation_step(period: float, timestep: float) -> float:
    """[s] the MuJoCo step a replay uses for a plan sampled every ``period``: the largest step
    no longer than ``timestep`` that divides the period."""
    return period / math.ceil(period / timestep - 1e-9)


#: A control law of the stabilizer that a zero gain turns off: (switch, the law's name, the gains
#: that act only through it). A gain given for a law that is off would change nothing.
SWITCHED_LAWS = (("step_adjustment", "step adjustment", ("step_limit", "step_inward")),
                 ("com_admittance", "the CoM admittance", ("com_leak", "com_limit", "zmp_filter", "zmp_deadband")))


def stabilizer_gains(robot_gains: dict, setting, where: str = "'the robot'") -> StabilizerGains:
    """The stabilizer's gains: the defaults, then the robot's (``robot_gains``, its
    ``[replay.stabilizer]``), then ``setting`` when it is a dict of gains.

    A gain in ``setting`` of a law that is off (:data:`SWITCHED_LAWS`: its switch is 0, in the
    robot's gains or in ``setting``) is refused: it would have no effect."""
    try:
        robot = StabilizerGains.from_dict(robot_gains).to_dict()
    except ConfigError as exc:
        raise ConfigError(f"robot {where}, [replay.stabilizer]: {exc}") from None
    given = setting if isinstance(setting, dict) else {}
    gains = StabilizerGains.from_dict({**robot, **given})
    for switch, law, dependent in SWITCHED_LAWS:
        idle = [g for g in dependent if g in given]
        if idle and getattr(gains, switch) == 0:
            who = (f"{switch} = 0 turns off" if switch in given else
                   f"robot {where} turns off ({switch} = 0 in its stabilizer gains)")
            raise ConfigError(f"stabilizer gain {idle[0]!r} acts only through {law}, which {who}: it would "
                              f"change nothing; give {switch} > 0 too, or leave {idle[0]!r} out")
    return gains
