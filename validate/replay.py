r"""Replay a plan in MuJoCo: joint PD tracking plus feed-forward, foot contact, fall detection.

Control, at every simulation step, for each actuated joint j (references interpolated from the
plan; the paper biped's six leg joints, every joint of a robot read from a URDF)::

    tau_j = tau_ff,j + kp (q_ref,j - q_j) + kd (v_ref,j - qdot_j)

applied by MuJoCo ``general`` actuators with ``ctrl = tau_ff + kp q_ref + kd v_ref`` and bias
``-kp q - kd qdot`` (the form of :mod:`walkgen.models.urdf_mujoco`'s actuators), so the damping is integrated
implicitly by ``implicitfast`` (an explicit PD with these gains on the paper's 1e-4 kg m^2 links
is unstable at a 1 ms step). Gains: :class:`walkgen.validation.options.ReplayOptions`, per robot
:mod:`walkgen.validation.robots`. Between plan samples q_ref is the cubic Hermite interpolant of
(q, q̇), v_ref and tau_ff are linear. After the plan's last sample its posture is held
(v_ref = 0, last feed-forward) for the settling time.

Start: the plan's first sample with the whole robot lowered by the static penetration of the
soft contact, found with ``mj_inverse`` (vertical force balance at rest), so the feet rest on
the ground under them (the floor or a tread: a plan that starts mid-walk may stand on a tread)
and nothing drops.

Everything robot-specific (model, coordinate conversion, actuated joints, feet, base pose) comes
from the reference's :class:`~walkgen.validation.robots.ReplayRobot`; the loop is the same for all.
The loop is a :class:`ReplayLoop` object whose parts (controller, command queue, external forces,
force plates, fall checks, sample records) are classes of this module, each testable alone; its
docstring gives the order of one simulation step.

The simulation step is the plan's sample period divided by the smallest whole number that
brings it to ``options.timestep`` or below, so the state is recorded exactly at the plan's
sample times (5 ms plan, 1 ms step: 5 sub-steps; 10 ms: 10).

Recorded at each sample time t_k: the state (q, q̇), the actuator torques and sole positions of
MuJoCo's forward pass at t_k; the foot contact forces and their centre of pressure are the
mean over the simulation steps nearest to t_k, in a window one sample period wide but at least
``options.cop_window`` (5 ms), what a force plate sampled at the plan's rate would report. The
fixed minimum keeps the meter's bandwidth independent of the plan's sampling: MuJoCo's soft
contact forces chatter at the simulation step (the measurement: docs/notes/replay-settings.md).
The contact forces are MuJoCo's, summed per foot by its contact sensors (the sole boxes' net
contact wrench, :class:`ContactMeter`). The centre of pressure is the point of
the plane the plan's ZMP is taken on (height z_0: the ``zmp_ref_z`` column on stairs, else the
floor) where the contact wrench has no horizontal moment:
:math:`x = (\sum x_i F_{z,i} - \sum (z_i - z_0) F_{x,i}) / \sum F_{z,i}`, and the same in y, over
the contact points i.

Fall, first cause wins:

* ``link_touched_ground``: a geom other than a foot in contact with the floor or a tread box,
  stair edges included (every step);
* ``trunk_too_low``: base height more than ``fall_drop`` below the plan's (every sample);
* ``trunk_pitched_over``: trunk pitch more than ``fall_pitch`` from the plan's (every sample);
* ``trunk_rolled_over``: trunk roll more than ``fall_roll`` from the plan's (3D robots, every sample);
* ``simulation_unstable``: a non-finite state or a MuJoCo bad-acceleration warning.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from walkgen.models.paper_biped import LEG_JOINTS, PLANAR_COORDINATES
from walkgen.models.terrain import terrain_geom_ids
from walkgen.models.urdf_mujoco import foot_contact_sensors
from walkgen.planner.terrain import ground_height
from walkgen.validation.estimator import EstimateErrors, StateEstimator
from walkgen.validation.options import ReplayOptions
from walkgen.validation.reference import ReplayReference
from walkgen.validation.robots import SIDE_ORDER, ReplayRobot
from walkgen.validation.sensors import SimulatedSensors
from walkgen.validation.stabilizer import Stabilizer

#: values of a foot's contact sensor: found, force (3), torque (3), position (3) (FOOT_SENSOR_FIELDS)
FOOT_SENSOR_WIDTH = 10

FALL_REASONS = ("link_touched_ground", "trunk_too_low", "trunk_pitched_over", "trunk_rolled_over",
                "simulation_unstable")


@dataclass(frozen=True)
class FallEvent:
    """When and why the robot was declared fallen."""

    time: float  #: [s]
    reason: str  #: one of FALL_REASONS
    message: str  #: human-readable detail


@dataclass
class SimTrace:
    """The simulated run, recorded at the plan's sample times (continued through settling).

    Arrays are (T, ·) on ``t``; ``cop`` is NaN where no foot touches the floor.
    """

    t: np.ndarray  #: [s]
    q: np.ndarray  #: (T, nq) plan coordinate order [m, rad]
    qdot: np.ndarray  #: (T, nv) plan velocity convention [m/s, rad/s]
    cop: np.ndarray  #: (T, 2) centre of pressure (x, y) of the foot contact forces [m]
    fz_left: np.ndarray  #: (T,) vertical contact force on the left foot [N]
    fz_right: np.ndarray  #: (T,) [N]
    fx_left: np.ndarray  #: (T,) horizontal contact force on the left foot [N]
    fx_right: np.ndarray  #: (T,) [N]
    torque: np.ndarray  #: (T, nu) actuated-joint torques [N m], ``actuated`` order
    sole: np.ndarray  #: (T, 2, 3) sole centres, left and right [m]
    foot_contact: np.ndarray  #: (T, 2) bool: the foot touched the floor within the sample's window
    timestep: float  #: [s] simulation step used
    substeps: int  #: simulation steps per plan sample
    base_offset: float  #: [m] initial lowering of the base: the feet's static penetration
    peak_torque: np.ndarray  #: (nu,) largest ``|torque|`` over every step of the walk, up to a fall [N m]
    wall_time: float  #: [s] wall-clock time of the simulation loop
    simulated_time: float  #: [s]
    walk_samples: int  #: number of samples that belong to the plan (the rest is settling)
    fall: FallEvent | None = None
    coordinate_names: tuple = PLANAR_COORDINATES  #: names of the columns of q
    actuated: tuple = LEG_JOINTS  #: names of the columns of torque
    kp: np.ndarray | None = None  #: (nu,) PD stiffness used [N m/rad]
    kd: np.ndarray | None = None  #: (nu,) PD damping used [N m s/rad]
    #: the stabilizer's largest DCM error, base offset, foot angle and step adjustment (None: open loop)
    stabilizer_effort: dict | None = None
    #: the state estimator's errors against MuJoCo's state during the walk: quantity -> {unit, rms, max}
    #: (:meth:`walkgen.validation.estimator.EstimateErrors.summary`; None: open loop, no estimator)
    estimator_errors: dict | None = None
    #: the estimate against MuJoCo's state at every controller tick, as ``estimate.csv`` columns
    #: (:meth:`walkgen.validation.estimator.EstimateErrors.columns`; None: open loop)
    estimate: dict | None = None


def interpolate_references(ref: ReplayReference, substeps: int, settle_samples: int, q=None, v=None):
    """q_ref, v_ref, tau_ff on the simulation grid: (N, n), (N, n), (N, nu), N = (T - 1 + settle) substeps + 1.

    ``q``, ``v`` (T, n): the columns to interpolate, default ``ref.q``, ``ref.v`` (the replay
    passes the actuated joints' columns).
    """
    q = ref.q if q is None else q
    v = ref.v if v is None else v
    ff, h = ref.tau_ff, ref.dt
    s = np.arange(substeps) / substeps  # fractions within one plan interval
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s  # cubic Hermite basis on [0, 1]
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    q0, q1, v0, v1 = q[:-1, None], q[1:, None], v[:-1, None], v[1:, None]
    qi = (h00[:, None] * q0 + h10[:, None] * h * v0 + h01[:, None] * q1 + h11[:, None] * h * v1)
    vi = (1 - s)[:, None] * v0 + s[:, None] * v1
    fi = (1 - s)[:, None] * ff[:-1, None] + s[:, None] * ff[1:, None]
    n_hold = settle_samples * substeps + 1
    q_ref = np.vstack([qi.reshape(-1, q.shape[1]), np.tile(q[-1], (n_hold, 1))])
    v_ref = np.vstack([vi.reshape(-1, v.shape[1]), np.zeros((n_hold, v.shape[1]))])
    tau = np.vstack([fi.reshape(-1, ff.shape[1]), np.tile(ff[-1], (n_hold, 1))])
    return q_ref, v_ref, tau


def cop_windows(n: int, substeps: int, width: int, steps_done: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulation steps [lo, hi) averaged into each of the n recorded samples: ``width`` steps
    centred on the sample's step k·substeps, cut to the steps simulated (0 .. steps_done-1)."""
    centre = np.arange(n) * substeps - width // 2
    return np.clip(centre, 0, steps_done), np.clip(centre + width, 0, steps_done)


def resting_offset(m, d, qpos0: np.ndarray, rr: ReplayRobot, terrain=()) -> float:
    """Base-height offset [m] at which the robot in posture qpos0 (MuJoCo) rests on the ground (<= 0: sinks in).

    Solves, with ``mj_inverse`` at zero velocity and acceleration, for the height at which the
    ground's soft contact carries the robot's weight: the vertical root-row force is zero. The
    ground under each sole is the floor or the highest of the plan's tread boxes ``terrain`` there
    (a plan replanned mid-walk may start on a tread: measured from z = 0, it was lowered into it).
    """
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    # lazy: scipy is loaded only by the code that needs it
    from scipy.optimize import brentq

    def vertical_imbalance(dz: float) -> float:
        d.qpos[:] = qpos0
        d.qpos[rr.base_z_qpos] += dz
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_inverse(m, d)
        return float(d.qfrc_inverse[rr.base_z_dof])

    d.qpos[:] = qpos0
    mujoco.mj_kinematics(m, d)
    sole = np.array([d.site_xpos[m.site(rr.sole_sites[s]).id] for s in SIDE_ORDER])
    touching = -float(np.min(sole[:, 2] - ground_height(sole[:, :2], terrain)))
    if vertical_imbalance(touching) <= 0:  # already carried (a plan with soles below the floor)
        return touching
    deep = touching - 0.01
    if vertical_imbalance(deep) > 0:  # 1 cm deep still does not carry the weight
        return deep
    return float(brentq(vertical_imbalance, deep, touching, xtol=1e-12))


def set_pd_gains(m, actuator_ids: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
    """Make each actuator a PD controller with feed-forward: force = ctrl - kp q - kd q̇
    (the actuators of :mod:`walkgen.models.urdf_mujoco`, per-actuator gains)."""
    for a, p, dmp in zip(actuator_ids, kp, kd):
        m.actuator_gainprm[a, :] = 0.0
        m.actuator_gainprm[a, 0] = 1.0
        m.actuator_biasprm[a, :] = 0.0
        m.actuator_biasprm[a, 1] = -p
        m.actuator_biasprm[a, 2] = -dmp


class ContactMeter:
    """Foot contact forces of one forward pass, read from the sole boxes' MuJoCo contact sensors
    (:func:`walkgen.models.urdf_mujoco.foot_contact_sensors`: the number of each box's contacts and
    their net wrench, MuJoCo's own sums of its contact forces for either friction cone), and whether
    a non-foot geom touches the ground (the floor or a tread box).

    Robot geoms do not collide with each other (:mod:`walkgen.models.urdf_mujoco`), so every contact
    of a sole box is with the ground, and a foot touches while its box has a contact (carrying force
    or not). Contacts beyond the feet's are looked at only when there are some: ``d.ncon`` above the
    feet's count."""

    def __init__(self, m, rr: ReplayRobot):
        self.m = m
        # geom id -> whether it is ground (the floor or a tread box): a table look-up per contact
        self.is_ground = np.zeros(m.ngeom, dtype=bool)
        self.is_ground[[m.geom(rr.floor_geom).id, *terrain_geom_ids(m)]] = True
        self.side_of_geom = np.full(m.ngeom, -1)
        for i, s in enumerate(SIDE_ORDER):
            self.side_of_geom[m.geom(rr.foot_geoms[s]).id] = i
        width = FOOT_SENSOR_WIDTH
        columns = []
        for s in SIDE_ORDER:
            sensor = m.sensor(foot_contact_sensors()[s])
            if int(sensor.dim[0]) != width:
                raise ValueError(f"foot contact sensor {sensor.name!r} has {int(sensor.dim[0])} values, not {width}")
            adr = int(sensor.adr[0])
            columns.append(np.arange(adr, adr + width))
        self.columns = np.concatenate(columns)  #: sensordata addresses of the left foot's values, then the right's

    def measure(self, d):
        """(fz[2], fx[2], moment[2, 4], touching[2], intruder geom id or -1); moment[j] = the sums over
        the contacts of foot j of (F_z x - F_x z, F_z y - F_y z, F_x, F_y), world axes (module docstring):
        :meth:`wrenches` of :meth:`read`."""
        raw, intruder = self.read(d)
        return *self.wrenches(raw), intruder

    def read(self, d) -> tuple[np.ndarray, int]:
        """(the feet's sensor values (2 x 10) in a row, the geom id of a non-foot geom touching the
        ground or -1) of ``d``'s forward pass."""
        raw = d.sensordata[self.columns]
        found = raw[0] + raw[FOOT_SENSOR_WIDTH]  # the feet's contacts
        return raw, (self._intruder(d) if d.ncon > found else -1)

    @staticmethod
    def wrenches(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(fz (..., 2), fx (..., 2), moment (..., 2, 4), touching (..., 2)) of sensor rows ``raw``
        (..., 20) of :meth:`read`, one or many steps at once (the same operations).

        From foot j's sensor: the wrench the box exerts on the ground (force f, torque tau at the
        contacts' centroid p, world axes); the ground's on the foot is its opposite, F = -f, and its
        moment about the world origin M = p x F - tau, whose y and x components are the first two
        sums: sum (F_z x - F_x z) = -M_y and sum (F_z y - F_y z) = M_x."""
        r = np.asarray(raw).reshape(raw.shape[:-1] + (2, FOOT_SENSOR_WIDTH))
        n, fxw, fyw, fzw, tx, ty, px, py, pz = (r[..., c] for c in (0, 1, 2, 3, 4, 5, 7, 8, 9))
        Fx, Fy, Fz = -fxw, -fyw, -fzw
        Mx = py * Fz - pz * Fy - tx
        My = pz * Fx - px * Fz - ty
        return Fz, Fx, np.stack([-My, Mx, Fx, Fy], axis=-1), n > 0

    def _intruder(self, d) -> int:
        """The geom id of a non-foot geom touching the ground (penetrating: distance < 0) in ``d``'s
        contacts, or -1."""
        con = d.contact
        geom = con.geom
        floor_first = self.is_ground[geom[:, 0]]
        with_floor = floor_first | self.is_ground[geom[:, 1]]
        other = np.where(floor_first, geom[:, 1], geom[:, 0])
        intruders = np.nonzero(with_floor & (self.side_of_geom[other] < 0) & (con.dist < 0))[0]
        return int(other[intruders[0]]) if intruders.size else -1


class _Finished:
    """An array of :class:`ForcePlates`, read once the steps stored since the last read are turned
    into wrenches (a descriptor: ``plates.fz`` finishes, then gives ``plates._fz``)."""

    def __init__(self, doc: str):
        self.__doc__ = doc

    def __set_name__(self, owner, name: str) -> None:
        self.stored = "_" + name

    def __get__(self, plates, owner=None):
        if plates is None:
            return self
        plates._finish()
        return getattr(plates, self.stored)


class ForcePlates:
    """The feet's contact forces at every simulation step (one :class:`ContactMeter` reading per
    step), and their means: over a run of steps (what a foot force-torque sensor reports at a
    control tick) and over each sample's window (the trace's force plates, module docstring).

    A step stores the sensors' values as they are; :attr:`fz`, :attr:`fx`, :attr:`moment` and
    :attr:`touching` turn the steps stored since they were last read into wrenches, all at once
    (:meth:`ContactMeter.wrenches`)."""

    def __init__(self, meter: ContactMeter, n_steps: int):
        self.meter = meter
        self.raw = np.zeros((n_steps, 2 * FOOT_SENSOR_WIDTH))
        self._fz, self._fx = np.zeros((n_steps, 2)), np.zeros((n_steps, 2))
        self._moment = np.zeros((n_steps, 2, 4))
        self._touching = np.zeros((n_steps, 2), dtype=bool)
        self.steps_done = 0  #: steps recorded so far (0 .. steps_done - 1)
        self._finished = 0  #: steps turned into wrenches so far

    def record(self, i: int, d) -> int:
        """Store step ``i``'s readings from the forward pass in ``d``; the geom id of a non-foot geom
        touching the ground, or -1."""
        self.raw[i], intruder = self.meter.read(d)
        self.steps_done = i + 1
        return intruder

    def _finish(self) -> None:
        lo, hi = self._finished, self.steps_done
        if hi > lo:
            self._fz[lo:hi], self._fx[lo:hi], self._moment[lo:hi], self._touching[lo:hi] = \
                ContactMeter.wrenches(self.raw[lo:hi])
            self._finished = hi

    fz = _Finished("(n_steps, 2) vertical force on each foot [N] (rows up to ``steps_done``)")
    fx = _Finished("(n_steps, 2) force along x on each foot [N]")
    moment = _Finished("(n_steps, 2, 4) the moment sums of :meth:`ContactMeter.measure` of each foot")
    touching = _Finished("(n_steps, 2) bool: the foot's box has a contact")

    def mean(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """Per foot mean vertical force (2,) [N] and moment sums (2, 4) over the steps [lo, hi)."""
        return self.fz[lo:hi].mean(axis=0), self.moment[lo:hi].mean(axis=0)

    def samples(self, n: int, substeps: int, width: int, plane: np.ndarray):
        """(fz (n, 2), fx (n, 2), touching (n, 2), cop (n, 2)) of the first n samples: each the mean
        over its window of ``width`` steps (:func:`cop_windows`); the CoP on the plane of height
        ``plane`` (n,) [m], NaN where no foot touches."""
        steps_done = self.steps_done
        lo, hi = cop_windows(n, substeps, width, steps_done)

        def window_sum(x):
            c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x[:steps_done], axis=0)])
            return c[hi] - c[lo]

        count = np.maximum(hi - lo, 1)[:, None]
        fz_mean, fx_mean = window_sum(self.fz) / count, window_sum(self.fx) / count
        mom_mean = window_sum(self.moment.sum(axis=1)) / count  # both feet
        touch = window_sum(self.touching.astype(float)) > 0
        total = fz_mean.sum(axis=1)
        moment = mom_mean[:, :2] + plane[:, None] * mom_mean[:, 2:]  # sum F_z x - (z - z0) F_x, and in y
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where((touch.any(axis=1) & (total > 0))[:, None], moment / total[:, None], np.nan)
        return fz_mean, fx_mean, touch, cop


class CommandQueue:
    """The commands' way to the joints: each reaches them ``delay_steps`` simulation steps after it
    was sent; until the first arrives the joints get ``first`` (the ``delay`` perturbation)."""

    def __init__(self, delay_steps: int, first: np.ndarray):
        self.delay_steps = delay_steps
        self.queue = collections.deque([first] * delay_steps)

    def send(self, command: np.ndarray) -> np.ndarray:
        """Send ``command``; the one that reaches the joints at this step."""
        if not self.delay_steps:
            return command
        self.queue.append(command)
        return self.queue.popleft()


class ExternalForces:
    """The external forces of the loop (a push's, :class:`~walkgen.validation.perturbations.PushForce`):
    before each simulation step ``d.xfrc_applied`` is cleared and each force adds its wrench at
    the step's start time (``force.apply(d, t)``)."""

    def __init__(self, forces=()):
        self.forces = list(forces)

    def add(self, force) -> None:
        self.forces.append(force)

    def __bool__(self) -> bool:
        return bool(self.forces)

    def before_step(self, d, t: float) -> None:
        d.xfrc_applied[:] = 0.0
        for force in self.forces:
            force.apply(d, t)


class FallChecks:
    """Whether the robot fell (module docstring, first cause wins): a link on the ground at every
    step, the trunk's height and tilt against the plan's at every sample."""

    def __init__(self, m, ref: ReplayReference, opts: ReplayOptions):
        self.m, self.ref, self.opts = m, ref, opts

    def contact(self, intruder: int, t: float) -> FallEvent | None:
        """The fall of a non-foot geom ``intruder`` (-1: none) touching the ground at ``t``."""
        if intruder < 0:
            return None
        link = self.m.body(self.m.geom_bodyid[intruder]).name
        return FallEvent(t, "link_touched_ground", f"link {link!r} touched the ground")

    def state(self, d, q: np.ndarray, k: int, t: float) -> FallEvent | None:
        """The fall of the state ``q`` (plan coordinates) at sample ``k`` (time ``t``), or None."""
        ref = self.ref
        return _check_state(d, q, ref.q[min(k, ref.t.size - 1)], t, self.opts, ref.robot)


class Controller(Protocol):
    """The walking controller between the plan and the joints' servos.

    :meth:`start` is called once, before the first step, with the loop (its robot ``loop.rr``,
    model ``loop.m`` and data ``loop.d``, force plates ``loop.plates``, servo stiffness ``loop.kp``,
    sole sites ``loop.sites``); :meth:`command` at every simulation step with the plan's command
    (``ctrl = tau_ff + kp q_ref + kd v_ref``, actuated order) returns the command sent to the
    servos (it may read the sensors through the loop's parts); :meth:`after_step` after each
    step's ``mj_step`` and force plates (its forward pass: what sensors sample)."""

    def start(self, loop: ReplayLoop) -> None: ...

    def command(self, step: int, t: float, planned: np.ndarray) -> np.ndarray: ...

    def after_step(self, step: int) -> None: ...

    def effort(self) -> dict | None: ...

    def estimator_errors(self, until: float) -> dict | None: ...

    def estimate_columns(self) -> dict | None: ...


class OpenLoop:
    """The plan's commands, unchanged."""

    def start(self, loop: ReplayLoop) -> None:
        pass

    def command(self, step: int, t: float, planned: np.ndarray) -> np.ndarray:
        return planned

    def after_step(self, step: int) -> None:
        pass

    def effort(self) -> None:
        return None

    def estimator_errors(self, until: float) -> None:
        return None

    def estimate_columns(self) -> None:
        return None


class StabilizedControl:
    """The plan's commands with the :class:`~walkgen.validation.stabilizer.Stabilizer`'s offsets:
    every ``period_steps`` steps the :class:`~walkgen.validation.estimator.StateEstimator` reads the
    robot's simulated sensors (:class:`~walkgen.validation.sensors.SimulatedSensors`: the robot's
    sensor models with every noise times ``noise_scale``, drawn from a generator seeded with
    ``seed``), the stabilizer reads the estimate, and its joint offsets dq [rad] become command
    offsets ``kp dq``, held until the next tick. The estimate is compared with MuJoCo's state at
    every tick (:class:`~walkgen.validation.estimator.EstimateErrors`)."""

    def __init__(self, gains, period_steps: int, noise_scale: float = 0.0, seed: int = 0):
        self.gains = gains
        self.period_steps = period_steps
        self.noise_scale, self.seed = float(noise_scale), seed

    def start(self, loop: ReplayLoop) -> None:
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        self.loop, self.rr, self.kp = loop, loop.rr, loop.kp
        self.stabilizer = Stabilizer(loop.ref, loop.kp, self.gains)
        m, d, rr = loop.m, loop.d, loop.rr
        self.sensors = SimulatedSensors(m, rr, rr.robot.sensors.scaled(self.noise_scale), self.period_steps,
                                        loop.plates.fz.shape[0], np.random.default_rng(self.seed), loop.plates)
        d.ctrl[loop.act] = loop.ctrl[0]  # the first command: the accelerometer and foot sensors read its forward pass
        mujoco.mj_forward(m, d)
        fz, _, mom, touching, _ = loop.plates.meter.measure(d)  # what the sensors hold before the first step
        self.sensors.start(d, rr.from_mujoco(d.qpos, d.qvel)[0][rr.q_index], fz, mom)
        self.touching0 = touching
        self.estimator = StateEstimator(loop.ref, self.stabilizer.omega, self.period_steps * float(m.opt.timestep))
        self.errors = EstimateErrors(rr, self.stabilizer.omega)
        self.offset = np.zeros(loop.act.size)

    def command(self, step: int, t: float, planned: np.ndarray) -> np.ndarray:
        tick = step % self.period_steps == 0
        if tick or self.sensors.enc.needed[step]:  # the state at the step's start: the encoders and the truth
            loop, rr = self.loop, self.rr
            q, v = loop.state_at_start(step)
            self.sensors.sample_encoders(step, q[rr.q_index])
        if tick:
            est = self.estimator.update(self.sensors.read(step), t)
            self.estimate = est  # the last tick's (the replanning controller reads it)
            touching = loop.plates.touching[step - 1] if step > 0 else self.touching0
            self.errors.add(est, q, v, touching, t)
            self.offset = self.kp * self.stabilizer.update(est, t)
        return planned + self.offset

    def after_step(self, step: int) -> None:
        self.sensors.sample(step, self.loop.d)

    def effort(self) -> dict:
        return self.stabilizer.effort()

    def estimator_errors(self, until: float) -> dict:
        return self.errors.summary(until)

    def estimate_columns(self) -> dict:
        return self.errors.columns()


def controller_for(opts: ReplayOptions, timestep: float, sensor_noise: float = 0.0, seed: int = 0) -> Controller:
    """The controller ``opts`` ask for (resolved options): open loop, or the stabilizer with its
    gains, at its control period rounded to simulation steps of ``timestep`` [s], on the robot's
    sensors with their noise times ``sensor_noise`` (drawn from a generator seeded with ``seed``)."""
    if opts.stabilizer is None:
        return OpenLoop()
    period = max(1, int(round(opts.stabilizer.control_period / timestep)))
    return StabilizedControl(opts.stabilizer, period, sensor_noise, seed)


class SampleRecorder:
    """The trace's per-sample records: the state at each sample time, and the actuator torques and
    sole positions of the forward pass of the sample's first step."""

    def __init__(self, rr: ReplayRobot, sites: list, n_samples: int, nq: int, nv: int, nu: int):
        self.rr, self.sites = rr, sites
        self.q = np.full((n_samples, nq), np.nan)
        self.qdot = np.full((n_samples, nv), np.nan)
        self.torque = np.full((n_samples, nu), np.nan)
        self.sole = np.full((n_samples, 2, 3), np.nan)

    def state(self, k: int, d) -> np.ndarray:
        """Record the state of ``d`` as sample ``k``; its q (plan coordinates)."""
        self.q[k], self.qdot[k] = self.rr.from_mujoco(d.qpos, d.qvel)
        return self.q[k]

    def forward_pass(self, k: int, d, force: np.ndarray) -> None:
        self.torque[k] = force
        self.sole[k] = d.site_xpos[self.sites]


class ReplayLoop:
    """One replay of ``ref`` on ``mj_model``: its parts and the simulation loop (:meth:`run`).

    Parts: the servo references on the simulation grid (``ctrl``), the ``controller``
    (:class:`Controller`; None: :func:`controller_for` the options, built when the loop runs),
    the ``queue`` (:class:`CommandQueue`), the external ``forces`` (:class:`ExternalForces`), the
    ``plates`` (:class:`ForcePlates`), the ``falls`` (:class:`FallChecks`) and the ``record``
    (:class:`SampleRecorder`).

    What a perturbation changes in the loop (:meth:`walkgen.validation.perturbations.Perturbation.join`,
    before :meth:`run`): ``forces`` (add one), ``command_delay`` [s] (the queue's delay, rounded
    to whole steps when the loop runs) and ``sensor_noise`` (the scale of the robot's sensor noise
    the default controller's sensors read, drawn from a generator seeded with ``seed``).

    One simulation step i at time t (:meth:`step`)::

        controller: read sensors (on its ticks), command = f(plan's ctrl[i], sensors)
        command queue: the command that reaches the servos now (delay)
        apply: d.ctrl <- command; external forces -> xfrc_applied
        mj_step (its forward pass runs at the state of t)
        meter: the force plates record step i; controller.after_step(i); peak torques; a sample's
               torques and soles
        checks: a link on the ground (every step), trunk height and tilt (a sample's first step)

    The state of sample k is recorded before its first step.
    """

    def __init__(self, ref: ReplayReference, mj_model, options: ReplayOptions, controller: Controller | None = None,
                 progress=None, seed: int = 0):
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        self.ref, self.rr, self.m = ref, ref.robot, mj_model
        rr, m = self.rr, mj_model
        self.opts = opts = options.resolved()
        self.progress = progress or (lambda msg: None)
        self.substeps = int(round(ref.dt / m.opt.timestep))
        self.act = rr.actuator_ids(m)
        self.kp, self.kd = rr.gains(m, opts.kp, opts.kd)
        set_pd_gains(m, self.act, self.kp, self.kd)
        self.d = d = mujoco.MjData(m)
        self.settle_samples = int(math.ceil(opts.settle / ref.dt - 1e-9))
        q_ref, v_ref, tau_ff = interpolate_references(ref, self.substeps, self.settle_samples,
                                                      ref.q[:, rr.q_index], ref.v[:, rr.v_index])
        if not opts.feedforward:
            tau_ff = np.zeros_like(tau_ff)
        self.ctrl = tau_ff + self.kp * q_ref + self.kd * v_ref
        self.n_samples = ref.t.size + self.settle_samples
        self.t_rec = ref.t[0] + np.arange(self.n_samples) * ref.dt

        qpos0, qvel0 = rr.to_mujoco(ref.q[0], ref.v[0])
        self.offset = resting_offset(m, d, qpos0, rr, ref.terrain)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos0
        d.qpos[rr.base_z_qpos] += self.offset
        d.qvel[:] = qvel0
        d.time = float(ref.t[0])

        self.sites = [m.site(rr.sole_sites[s]).id for s in SIDE_ORDER]
        self.plates = ForcePlates(ContactMeter(m, rr), (self.n_samples - 1) * self.substeps + 1)
        self.controller = controller
        self.forces = ExternalForces()
        self.command_delay = 0.0
        self.sensor_noise = 0.0
        self.seed = seed
        self.falls = FallChecks(m, ref, opts)
        self.fall: FallEvent | None = None  #: the fall, once detected (a replanning controller then stops)
        self.record = SampleRecorder(rr, self.sites, self.n_samples, ref.q.shape[1], ref.v.shape[1], self.act.size)

    def state_at_start(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in plan coordinates of the state now, at the start of simulation step ``i``: the
        sample's record when ``i`` starts a sample (recorded just before), else converted from
        MuJoCo's."""
        k, j = divmod(i, self.substeps)
        if j == 0:
            return self.record.q[k], self.record.qdot[k]
        return self.rr.from_mujoco(self.d.qpos, self.d.qvel)

    def step(self, i: int) -> tuple[float, int]:
        """Simulation step ``i`` (class docstring) up to the meter; (its start time t [s], the geom id
        of a non-foot geom touching the ground or -1)."""
        # lazy: MuJoCo is loaded only by the code that needs it
        import mujoco

        d = self.d
        t = d.time
        d.ctrl[self.act] = self.queue.send(self.controller.command(i, t, self.ctrl[i]))
        if self.forces:
            self.forces.before_step(d, t)
        mujoco.mj_step(self.m, d)
        # mj_step's forward pass ran at the state of t: its contacts and forces belong there.
        intruder = self.plates.record(i, d)
        self.controller.after_step(i)
        return t, intruder

    def run(self) -> SimTrace:
        """Simulate until the end of settling, or ``after_fall`` after a fall; the trace."""
        ref, d, opts, substeps = self.ref, self.d, self.opts, self.substeps
        n_samples, T_plan = self.n_samples, ref.t.size
        timestep = float(self.m.opt.timestep)
        if self.controller is None:
            self.controller = controller_for(opts, timestep, self.sensor_noise, self.seed)
        self.queue = CommandQueue(int(round(self.command_delay / timestep)), self.ctrl[0])
        self.controller.start(self)
        peak = np.zeros(self.act.size)
        fall: FallEvent | None = None
        self.fall = None
        stop_sample = n_samples
        walk_steps = (T_plan - 1) * substeps
        report_every = max(1, n_samples // 10)
        start = time.perf_counter()
        k = 0
        for k in range(n_samples):
            q = self.record.state(k, d)
            last = k == n_samples - 1 or k == stop_sample - 1
            for j in range(1 if last else substeps):
                i = k * substeps + j
                t_step, intruder = self.step(i)
                force = d.actuator_force[self.act]
                if fall is None and i <= walk_steps:
                    np.maximum(peak, np.abs(force), out=peak)
                if j == 0:
                    self.record.forward_pass(k, d, force)
                if fall is None:
                    fall = self.falls.contact(intruder, t_step)
                    if fall is None and j == 0:
                        fall = self.falls.state(d, q, k, self.t_rec[k])
                    if fall is not None:
                        self.fall = fall  # what the controllers may read (a replanning one stops replanning)
                        after = 0 if fall.reason == "simulation_unstable" else int(round(opts.after_fall / ref.dt))
                        stop_sample = min(n_samples, k + 1 + after)
                        self.progress(f"  fell at t = {fall.time:.3f} s: {fall.message}")
                        if fall.reason == "simulation_unstable":
                            break
            if k % report_every == 0 and k > 0:
                self.progress(f"  simulated {self.t_rec[k]:.2f} / {self.t_rec[-1]:.2f} s")
            if k + 1 >= stop_sample:
                break
        wall = time.perf_counter() - start
        return self._trace(k + 1, peak, fall, wall)

    def _trace(self, n: int, peak: np.ndarray, fall: FallEvent | None, wall: float) -> SimTrace:
        ref, m, rr, rec = self.ref, self.m, self.rr, self.record
        T_plan = ref.t.size
        width = max(self.substeps, int(round(self.opts.cop_window / m.opt.timestep)))
        plane = np.zeros(n) if ref.zmp_plane is None else \
            np.concatenate([ref.zmp_plane, np.full(max(n - T_plan, 0), ref.zmp_plane[-1])])[:n]
        fz, fx, touch, cop = self.plates.samples(n, self.substeps, width, plane)
        return SimTrace(
            t=self.t_rec[:n], q=rec.q[:n], qdot=rec.qdot[:n], cop=cop,
            fz_left=fz[:, 0], fz_right=fz[:, 1], fx_left=fx[:, 0], fx_right=fx[:, 1],
            torque=rec.torque[:n], sole=rec.sole[:n], foot_contact=touch,
            timestep=float(m.opt.timestep), substeps=self.substeps, base_offset=float(self.offset),
            peak_torque=peak, wall_time=wall, simulated_time=float(self.d.time - ref.t[0]),
            walk_samples=min(T_plan, n), fall=fall, coordinate_names=tuple(rr.coordinate_names),
            actuated=tuple(rr.actuated), kp=self.kp, kd=self.kd, stabilizer_effort=self.controller.effort(),
            estimator_errors=self.controller.estimator_errors(float(ref.t[-1]) if fall is None else fall.time),
            estimate=self.controller.estimate_columns())


def simulate(ref: ReplayReference, mj_model, options: ReplayOptions, progress=None, perturbations=(),
             meta: dict | None = None, seed: int = 0, controller: Controller | None = None) -> SimTrace:
    """Run the replay of ``ref`` on ``mj_model`` (whose timestep divides the plan period): a
    :class:`ReplayLoop` with the controller the options ask for and the ``perturbations`` that act
    in the loop.

    ``mj_model`` is the model ``ref.robot`` built (:meth:`~walkgen.validation.robots.ReplayRobot.load_model`),
    with the model perturbations already applied.
    ``options.stabilizer``: gains of the :class:`~walkgen.validation.stabilizer.Stabilizer` that
    offsets the position references every ``control_period`` from the robot's sensors (None: open loop).
    ``perturbations``: :class:`~walkgen.validation.perturbations.Perturbation` s, each joining the
    loop (:meth:`~walkgen.validation.perturbations.Perturbation.join`: pushes as external forces,
    a command delay, the scale of the sensors' noise, which the state estimator reads; the others
    do nothing here), with the plan's ``plan.json`` (``meta``) for their times; ``seed`` seeds the
    sensors' noise: the same seed, the same replay.
    The ``delay`` perturbation: the servo's commands (references, feed-forward and the
    stabilizer's offsets, computed from the state at t) reach the joints at t + delay, rounded to
    whole simulation steps; before the first command arrives the joints hold the plan's first
    one. The servo's own PD on the joint encoders runs in the drives and is not delayed.
    ``controller``: the loop's :class:`Controller` (None: the one the options ask for).
    """
    loop = ReplayLoop(ref, mj_model, options, controller=controller, progress=progress, seed=seed)
    for p in perturbations:
        p.join(loop, meta)
    return loop.run()


def _check_state(d, q: np.ndarray, q_plan: np.ndarray, t: float, opts: ReplayOptions,
                 rr: ReplayRobot) -> FallEvent | None:
    # lazy: MuJoCo is loaded only by the code that needs it
    import mujoco

    if not np.all(np.isfinite(q)) or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
        return FallEvent(t, "simulation_unstable", "the simulation diverged (non-finite state or bad "
                                                   "acceleration): gains too stiff for the timestep?")
    z, z_plan = rr.base_position(q[None])[0, 2], rr.base_position(q_plan[None])[0, 2]
    drop = z_plan - z
    if drop > opts.fall_drop:
        return FallEvent(t, "trunk_too_low", f"base {drop:.3f} m below its planned height (limit {opts.fall_drop} m)")
    pitch, roll = rr.tilt(q, q_plan)
    if abs(pitch) > opts.fall_pitch:
        return FallEvent(t, "trunk_pitched_over", f"trunk pitch {pitch:+.3f} rad from the plan's "
                                                  f"(limit {opts.fall_pitch} rad)")
    if abs(roll) > opts.fall_roll:
        return FallEvent(t, "trunk_rolled_over", f"trunk roll {roll:+.3f} rad from the plan's "
                                                 f"(limit {opts.fall_roll} rad)")
    return None
