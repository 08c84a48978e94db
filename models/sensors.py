r"""What a robot's sensors are like: the ``[sensors]`` table of a robot file (:class:`SensorModels`).

Three kinds of sensor, each with its noise, its output rate and its latency (``docs/robots.md``
lists every key and, in ``docs/sensors.md``, where each robot's numbers come from):

* **joint encoders** (:class:`EncoderModel`): the reading is the angle rounded to ``resolution``
  [rad] plus white noise of standard deviation ``noise`` [rad];
* **an IMU on the base** (:class:`ImuModel`): a gyroscope (angular velocity, base axes) and an
  accelerometer (specific force :math:`R^T(\ddot p - g)`, base axes), each with a white noise of
  density :math:`N` (datasheet "noise density": [rad/s/√Hz], [m/s²/√Hz]; a sample at the output
  rate f has the standard deviation :math:`N\sqrt{f}`) and a bias of standard deviation
  :math:`B` (``*_bias``: [rad/s], [m/s²]; the bias instability of the datasheet, drawn once
  per run: over a walk of 10-30 s it is constant);
* **a force-torque sensor in each foot** (:class:`ForceTorqueModel`): the ground force (sole
  axes) with white noise ``force_noise`` [N] per axis and a bias ``force_bias`` [N] drawn once per
  run, and the two tilting moments about the sole centre with ``torque_noise`` and
  ``torque_bias`` [N m].

``rate`` [Hz] is how often a sensor delivers a new sample (held until the next) and ``latency``
[s] how old a sample is when the controller gets it. The simulated sensors are in
:mod:`walkgen.validation.sensors`. :meth:`SensorModels.scaled` gives the same sensors with every
noise, bias and resolution multiplied by a factor (0: perfect sensors; the ``sensor_noise``
perturbation's ``scale``).

A robot file's ``[sensors]`` may give any subset of the keys; the rest are those of
:data:`GENERIC_SENSORS` (the paper biped's: a generic research biped's parts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from walkgen.errors import RobotFileError
from walkgen.inputs import finite_number, unknown_keys

#: [rad/s] of 1 degree per second, [m/s^2] of 1 g: datasheet units.
DEG = math.pi / 180.0
G0 = 9.80665


@dataclass(frozen=True)
class EncoderModel:
    """Joint encoders (every actuated joint alike)."""

    resolution: float = 2 * math.pi / 2**17  #: [rad] one count (17-bit absolute encoder on the joint)
    noise: float = 0.0  #: [rad] white noise on each reading, standard deviation
    rate: float = 1000.0  #: [Hz]
    latency: float = 0.0  #: [s] read in the control cycle that sends the command


@dataclass(frozen=True)
class ImuModel:
    """Gyroscope and accelerometer of the base IMU."""

    gyro_noise_density: float = 0.014 * DEG  #: [rad/s/√Hz] (Bosch BMI088: 0.014 °/s/√Hz)
    gyro_bias: float = 2.0 * DEG / 3600.0  #: [rad/s] bias instability (BMI088: 2 °/h)
    accel_noise_density: float = 175e-6 * G0  #: [m/s²/√Hz] (BMI088: 175 µg/√Hz)
    accel_bias: float = 1e-3 * G0  #: [m/s²] residual bias after calibration (1 mg)
    rate: float = 1000.0  #: [Hz]
    latency: float = 0.001  #: [s]


@dataclass(frozen=True)
class ForceTorqueModel:
    """The six-axis force-torque sensor of each foot."""

    force_noise: float = 0.5  #: [N] per axis, standard deviation
    force_bias: float = 2.0  #: [N] per axis, drawn once per run
    torque_noise: float = 0.02  #: [N m] per tilting moment
    torque_bias: float = 0.1  #: [N m]
    rate: float = 1000.0  #: [Hz]
    latency: float = 0.001  #: [s]


#: the keys of each sensor's table and the dataclass that holds them
_KINDS = {"encoders": EncoderModel, "imu": ImuModel, "feet": ForceTorqueModel}
#: fields that are not noise (kept by :meth:`SensorModels.scaled`)
_TIMING = ("rate", "latency")


@dataclass(frozen=True)
class SensorModels:
    """A robot's sensors: encoders, IMU, foot force-torque sensors, and where the numbers are from."""

    encoders: EncoderModel = EncoderModel()
    imu: ImuModel = ImuModel()
    feet: ForceTorqueModel = ForceTorqueModel()
    source: str = "generic research biped: 17-bit joint encoders, Bosch BMI088-class MEMS IMU, strain-gauge F/T"

    def scaled(self, factor: float) -> SensorModels:
        """The same sensors with every noise, bias and resolution times ``factor`` (rates and
        latencies unchanged); 0 gives perfect readings (still at the sensors' rates and latencies)."""
        if not (factor >= 0 and math.isfinite(factor)):
            raise ValueError(f"sensor noise scale must be a non-negative number, got {factor!r}")

        def scale(model):
            return replace(model, **{f.name: getattr(model, f.name) * factor for f in fields(model)
                                     if f.name not in _TIMING})
        return replace(self, encoders=scale(self.encoders), imu=scale(self.imu), feet=scale(self.feet))

    def describe(self) -> str:
        """Every number of these sensors in one line (``walkgen robot check``'s ``sensors`` row), after
        their ``source`` when there is one."""
        e, i, f = self.encoders, self.imu, self.feet
        timing = lambda m: f"{m.rate:g} Hz, latency {m.latency * 1e3:g} ms"  # noqa: E731
        numbers = (f"encoders {e.resolution:.2e} rad resolution, {e.noise:.3g} rad noise, {timing(e)}; "
                   f"IMU gyro {i.gyro_noise_density:.2e} rad/s/sqrt(Hz), bias {i.gyro_bias:.2e} rad/s, accel "
                   f"{i.accel_noise_density:.2e} m/s^2/sqrt(Hz), bias {i.accel_bias:.2e} m/s^2, {timing(i)}; "
                   f"feet force {f.force_noise:g} N noise, {f.force_bias:g} N bias, moment {f.torque_noise:g} N m "
                   f"noise, {f.torque_bias:g} N m bias, {timing(f)}")
        return f"{self.source}: {numbers}" if self.source else numbers

    def timing_problem(self, step: float) -> str | None:
        """What a replay at simulation step ``step`` [s] cannot simulate as these sensors say, with
        the fix, or None: a ``rate`` above 1 / step (a sensor samples at most once per step, and
        the IMU's noise per sample is sized density × √rate: it would be modelled noisier than it
        is), an IMU's or foot sensors' ``latency`` below one step (their samples come from a step's
        forward pass, so they are read one step late at least), an encoders' ``latency`` between 0
        and one step (they are read at a step's start: no latency, or whole steps). Either was
        silently read otherwise (as one step, as 0). The replay's check (its step), the sweep's and
        ``walkgen robot check``'s (the replay's default step)."""
        ms = f"{step * 1e3:g} ms"
        smaller = "or a smaller replay timestep (the replay option 'timestep')"
        for kind in _KINDS:
            model = getattr(self, kind)
            if model.rate * step > 1.0 + 1e-9:
                noisier = (f", and its noise, sized density x sqrt(rate), {math.sqrt(model.rate * step):.3g} times "
                           f"too large" if kind == "imu" else "")
                return (f"sensors.{kind}.rate = {model.rate:g} Hz is above the replay's simulation rate, "
                        f"{1.0 / step:g} Hz (a {ms} step): a sensor is sampled at most once per step{noisier}; "
                        f"give a rate of at most {1.0 / step:g} Hz, {smaller}")
        for kind in ("imu", "feet"):
            latency = getattr(self, kind).latency
            if latency < step * (1.0 - 1e-9):
                return (f"sensors.{kind}.latency = {latency:g} s is below one simulation step ({ms}): the "
                        f"{'IMU is' if kind == 'imu' else 'foot sensors are'} read from a step's forward pass, so at "
                        f"least one step late, and {latency:g} s would be read as {step:g} s; give a latency of at "
                        f"least {step:g} s, {smaller}")
        latency = self.encoders.latency
        if 0.0 < latency < step * (1.0 - 1e-9):
            return (f"sensors.encoders.latency = {latency:g} s is below one simulation step ({ms}): the encoders "
                    f"are read at a step's start, with no latency (0) or whole steps, and {latency:g} s would be "
                    f"read as {round(latency / step) * step:g} s; give 0 or at least {step:g} s, {smaller}")
        return None

    def to_dict(self) -> dict:
        out = {k: {f.name: getattr(getattr(self, k), f.name) for f in fields(cls)} for k, cls in _KINDS.items()}
        return {"source": self.source, **out}


#: the paper biped's sensors, and the default of every key a robot file leaves out
GENERIC_SENSORS = SensorModels()


def read_sensor_table(data: dict, file: str) -> SensorModels:
    """The :class:`SensorModels` of a robot file's ``[sensors]`` table (``data``; empty: the
    generic ones). :class:`RobotFileError` names the file and the key for an unknown key, a
    value that is not a number, a negative noise, a rate or a latency out of range."""
    def error(message: str) -> RobotFileError:
        return RobotFileError(f"robot file {file!r}: {message}")

    if not isinstance(data, dict):
        raise error(f"[sensors] must be a table, got {data!r}")
    unknown = unknown_keys(data, {"source", *_KINDS}, name=lambda k: repr("sensors." + k))
    if unknown:
        raise error(f"{unknown}; valid keys of [sensors]: source, {', '.join(_KINDS)}")
    source = data.get("source", GENERIC_SENSORS.source if not data else "")
    if not isinstance(source, str):
        raise error(f"key 'sensors.source' must be a string, got {source!r}")
    models = {}
    for kind, cls in _KINDS.items():
        table = data.get(kind, {})
        if not isinstance(table, dict):
            raise error(f"[sensors.{kind}] must be a table, got {table!r}")
        names = [f.name for f in fields(cls)]
        bad = sorted(set(table) - set(names))
        if bad:
            listed = ", ".join(repr(f"sensors.{kind}.{k}") for k in bad)
            raise error(f"unknown key{'s' if len(bad) > 1 else ''} {listed}; "
                        f"valid keys of [sensors.{kind}]: {', '.join(names)}")
        values = {}
        for key, value in table.items():
            where = f"sensors.{kind}.{key}"
            if not finite_number(value):
                raise error(f"key {where!r} must be a number, got {value!r}")
            if key == "rate" and not value > 0:
                raise error(f"key {where!r} must be positive [Hz], got {value!r}")
            if key == "latency" and not 0 <= value <= 0.1:
                raise error(f"key {where!r} must be between 0 and 0.1 s, got {value!r}")
            if value < 0:
                raise error(f"key {where!r} must not be negative, got {value!r}")
            values[key] = float(value)
        models[kind] = cls(**values)
    return SensorModels(**models, source=source)
