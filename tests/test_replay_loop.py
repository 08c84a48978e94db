"""The replay loop's parts, each alone (command queue, pushes, force plates, fall checks), and the
loop with a controller of the test's own. Real MuJoCo models of the paper biped."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from walkgen.validation.options import ReplayOptions
from walkgen.validation.perturbations import PushForce
from walkgen.validation.replay import (
    CommandQueue,
    ContactMeter,
    ExternalForces,
    FallChecks,
    ForcePlates,
    OpenLoop,
    ReplayLoop,
    cop_windows,
    simulate,
)


@pytest.fixture(scope="module")
def replay_parts(default_plan):
    """(options, reference, a function making a fresh MuJoCo model) of the default walk, as the
    replay builds them, settling 0.1 s."""
    from walkgen.planner.plan import read_plan_csv
    from walkgen.validation.reference import build_reference
    from walkgen.validation.robots import replay_robot_for

    table = read_plan_csv(default_plan[1])
    rr = replay_robot_for(table)
    opts = ReplayOptions(settle=0.1).resolved(rr.robot)

    def load():
        return rr.load_model(opts.contact, timestep=table.dt / 5, armature=opts.armature)

    return opts, build_reference(table, rr, load(), opts.contact_height), load


# ---------------------------------------------------------------------- the parts alone
def test_the_command_queue_delays_by_whole_steps():
    first = np.array([-1.0])
    queue = CommandQueue(3, first)
    out = [float(queue.send(np.array([float(i)]))[0]) for i in range(6)]
    assert out == [-1.0, -1.0, -1.0, 0.0, 1.0, 2.0]
    command = np.array([4.0])
    assert CommandQueue(0, first).send(command) is command  # no delay: the command itself


def test_external_forces_push_in_their_windows_only(replay_parts):
    """Each push adds its force in its window [t0, t1); before each step the forces are cleared."""
    *_, load = replay_parts
    m = load()
    d = mujoco.MjData(m)
    forces = ExternalForces()
    assert not forces
    forces.add(PushForce(body=1, t0=0.2, t1=0.3, force=np.array([5.0, 0.0, 0.0])))
    forces.add(PushForce(body=1, t0=0.25, t1=0.35, force=np.array([0.0, 2.0, 0.0])))
    for t, first, second in [(0.1, 0, 0), (0.2, 1, 0), (0.25, 1, 1), (0.3 - 1e-6, 1, 1), (0.3, 0, 1), (0.35, 0, 0)]:
        forces.before_step(d, t)
        np.testing.assert_array_equal(d.xfrc_applied[1, :3], [5.0 * first, 2.0 * second, 0.0])
        assert not np.any(d.xfrc_applied[2:]) and not np.any(d.xfrc_applied[1, 3:])


def test_the_force_plates_average_windows_and_take_the_cop_on_the_plane():
    """Synthetic readings: the control-tick mean, each sample's window mean, the CoP as moment
    over force on the plane z0 (x = (sum F_z x - sum (z - z0) F_x) / sum F_z), NaN without contact;
    the sensors' values stored per step turned into the meter's wrenches when read, whenever read."""
    n_steps, substeps, width = 9, 2, 3
    plates = ForcePlates(meter=None, n_steps=n_steps)
    rng = np.random.default_rng(0)
    raw = rng.uniform(-1.0, 1.0, (n_steps, 2, 10))
    raw[..., 0] = 2.0  # contacts found
    raw[..., 3] = -rng.uniform(100.0, 200.0, (n_steps, 2))  # the box pushes the ground down
    raw[6:] = 0.0  # the last steps in the air
    for i in range(n_steps):
        plates.raw[i] = raw[i].ravel()
        plates.steps_done = i + 1
        if i == 3:  # read mid-way: the steps stored later are turned when read again
            np.testing.assert_array_equal(plates.fz[:4], -raw[:4, :, 3])
    for i in range(n_steps):
        fz, fx, moment, touching = ContactMeter.wrenches(plates.raw[i])
        np.testing.assert_array_equal(plates.fz[i], fz)
        np.testing.assert_array_equal(plates.moment[i], moment)
        np.testing.assert_array_equal(plates.touching[i], touching)
    np.testing.assert_array_equal(plates.touching, raw[..., 0] > 0)
    fz, mom = plates.mean(2, 5)
    np.testing.assert_allclose(fz, plates.fz[2:5].mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(mom, plates.moment[2:5].mean(axis=0), rtol=1e-15)
    n = 5
    plane = np.full(n, 0.1)
    fz_s, fx_s, touch, cop = plates.samples(n, substeps, width, plane)
    lo, hi = cop_windows(n, substeps, width, n_steps)
    assert list(lo) == [0, 1, 3, 5, 7] and list(hi) == [2, 4, 6, 8, 9]
    for k in range(n):
        window = slice(lo[k], hi[k])
        np.testing.assert_allclose(fz_s[k], plates.fz[window].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(fx_s[k], plates.fx[window].mean(axis=0), rtol=1e-12)
        if k < 4:
            m = plates.moment[window].sum(axis=1).mean(axis=0)
            assert touch[k].all()
            np.testing.assert_allclose(cop[k], (m[:2] + 0.1 * m[2:]) / fz_s[k].sum(), rtol=1e-12)
    assert not touch[4].any() and np.all(np.isnan(cop[4]))


def test_the_fall_checks_name_the_link_and_the_trunk(replay_parts):
    opts, ref, load = replay_parts
    m = load()
    d = mujoco.MjData(m)
    falls = FallChecks(m, ref, opts)
    assert falls.contact(-1, 0.5) is None
    trunk_geom = next(g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name == "trunk")
    fall = falls.contact(trunk_geom, 0.5)
    assert fall.reason == "link_touched_ground" and "'trunk'" in fall.message and fall.time == 0.5
    k = 10
    q = ref.q[k].copy()
    assert falls.state(d, q, k, 0.1) is None
    low = q.copy()
    low[1] -= opts.fall_drop + 1e-3  # planar root: x, z, pitch
    assert falls.state(d, low, k, 0.1).reason == "trunk_too_low"
    pitched = q.copy()
    pitched[2] += opts.fall_pitch + 1e-3
    assert falls.state(d, pitched, k, 0.1).reason == "trunk_pitched_over"
    assert falls.state(d, np.full_like(q, np.nan), k, 0.1).reason == "simulation_unstable"
    assert falls.state(d, q, ref.t.size + 50, 0.1) is None  # in settling: against the plan's last sample


# ---------------------------------------------------------------------- the loop with a controller of its own
class _LoggingOpenLoop(OpenLoop):
    """The plan's commands unchanged, logging when it is asked (a controller of the test's own)."""

    def start(self, loop):
        self.loop, self.calls, self.after = loop, [], []

    def command(self, step, t, planned):
        self.calls.append((step, t))
        return planned

    def after_step(self, step):
        assert self.loop.plates.steps_done == step + 1  # after the meter
        self.after.append(step)


class _KneeBend(OpenLoop):
    """The plan's commands with the knees' position references bent by ``dq`` [rad]."""

    def __init__(self, dq: float):
        self.dq = dq

    def start(self, loop):
        knees = [i for i, name in enumerate(loop.rr.actuated) if "knee" in name]
        assert knees, loop.rr.actuated
        self.offset = np.zeros(loop.act.size)
        self.offset[knees] = loop.kp[knees] * self.dq

    def command(self, step, t, planned):
        return planned + self.offset


def test_the_loop_takes_any_controller_once_per_step(replay_parts):
    """A controller of one's own is asked once per simulation step, at the step's time, in order;
    one that passes the plan's commands on gives the open loop's replay exactly; one that bends the
    knees changes it."""
    opts, ref, load = replay_parts
    nominal = simulate(ref, load(), opts)
    logging = _LoggingOpenLoop()
    own = ReplayLoop(ref, load(), opts, controller=logging).run()
    np.testing.assert_array_equal(own.q, nominal.q)
    np.testing.assert_array_equal(own.cop, nominal.cop)
    steps, times = np.array(logging.calls).T
    n_steps = (nominal.t.size - 1) * nominal.substeps + 1
    np.testing.assert_array_equal(steps, np.arange(n_steps))
    assert logging.after == list(range(n_steps))
    np.testing.assert_allclose(times, ref.t[0] + steps * nominal.timestep, atol=1e-12)
    assert logging.loop.plates.steps_done == n_steps
    bent = ReplayLoop(ref, load(), opts, controller=_KneeBend(0.05)).run()
    assert np.max(np.abs(bent.q - nominal.q)) > 1e-3


#: robot -> the base velocity (MuJoCo's qvel of its root) that makes its feet slip a little and
#: roll about the soles: friction forces inside the cone, unequal, so that the contact wrench has a
#: torque about the contacts' centroid (planar root x, z, pitch; free joint linear then angular).
SLIPPING = {"paper_biped": {0: 0.002, 2: 0.05}, "talos": {0: 0.002, 1: 0.001, 3: 0.05, 4: 0.03}}


@pytest.mark.parametrize("robot", sorted(SLIPPING))
@pytest.mark.parametrize("cone, condim", [("elliptic", 3), ("pyramidal", 3), ("pyramidal", 4), ("elliptic", 1),
                                          ("pyramidal", 1)])
def test_the_meter_reads_the_contact_forces_mujoco_reports(robot, cone, condim):
    """The meter's per-foot sums, read from the feet's MuJoCo contact sensors, are those of the
    contacts' ``mj_contactForce`` (normal and two tangential, contact frame), computed one by one
    here, for either friction cone and any contact dimension, standing pressed in and slipping."""
    from walkgen.models.registry import load_robot
    from walkgen.models.urdf_mujoco import ContactParams
    from walkgen.validation.replay import ContactMeter, resting_offset
    from walkgen.validation.robots import replay_robot

    rr = replay_robot(robot)
    m = rr.load_model(ContactParams(cone=cone, condim=condim), timestep=0.001, armature=0.0)
    d = mujoco.MjData(m)
    model = load_robot(robot)
    qpos, _ = rr.to_mujoco(model.q_neutral, np.zeros(model.model.nv))
    d.qpos[:] = qpos
    d.qpos[rr.base_z_qpos] += resting_offset(m, d, qpos, rr) - 2e-4  # pressed in: every contact loaded
    for i, v in SLIPPING[robot].items():
        d.qvel[i] = v
    mujoco.mj_forward(m, d)
    meter = ContactMeter(m, rr)
    contacts = np.arange(d.ncon)
    assert d.ncon >= 8 and np.all(d.contact.efc_address >= 0)
    f6 = np.zeros(6)
    expected = np.zeros((contacts.size, 3))
    for c in contacts:
        mujoco.mj_contactForce(m, d, c, f6)
        expected[c] = f6[:3]
    assert np.all(expected[:, 0] > 1.0)  # pressed: each carries weight
    if condim > 1:
        assert np.abs(expected[:, 1:]).max() > 0.1  # sliding: friction in the tangent plane
    fz, fx, moment, touching, intruder = meter.measure(d)
    world = np.array([d.contact.frame[c].reshape(3, 3).T @ expected[c] for c in range(d.ncon)])
    world *= np.where(meter.is_ground[d.contact.geom[:, 0]], 1.0, -1.0)[:, None]
    side = meter.side_of_geom[np.where(meter.is_ground[d.contact.geom[:, 0]], d.contact.geom[:, 1],
                                       d.contact.geom[:, 0])]
    for j in (0, 1):
        mine = side == j
        f, p = world[mine], d.contact.pos[mine]
        np.testing.assert_allclose(fz[j], f[:, 2].sum(), rtol=1e-12)
        np.testing.assert_allclose(fx[j], f[:, 0].sum(), rtol=1e-12, atol=1e-12)
        sums = [(f[:, 2] * p[:, 0] - f[:, 0] * p[:, 2]).sum(), (f[:, 2] * p[:, 1] - f[:, 1] * p[:, 2]).sum(),
                f[:, 0].sum(), f[:, 1].sum()]
        np.testing.assert_allclose(moment[j], sums, rtol=1e-12, atol=1e-12)
    assert touching.all() and intruder == -1
