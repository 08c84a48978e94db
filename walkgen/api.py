"""The Python API in three calls: :func:`plan`, :func:`validate`, :func:`read_plan` (and :func:`replan`,
:func:`dataset`).

.. code-block:: python

    import walkgen

    plan = walkgen.plan()                        # the paper's walk; or a TOML path, a WalkDescription, a dict
    print(plan.max_zmp_error())                  # [m] multibody ZMP - desired ZMP, every sample
    result = walkgen.validate(plan)              # MuJoCo replay, in memory
    print(result.verdict)                        # "walked", "walked, but off the plan (...)", "fell at ..."
    plan.write("out"); result.write("out")       # plan.csv, plan.json, validation.json, sim.csv

Every error a user can cause is a :class:`~walkgen.errors.WalkgenError` with a message that
names its cause.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import fields, replace

from walkgen.errors import ConfigError
from walkgen.inputs import describe
from walkgen.outputs import check_output_dir
from walkgen.planner import Plan, WalkDescription, plan_walk
from walkgen.planner.dataset import load_dataset, run_dataset
from walkgen.planner.plan import PlanTable, read_plan_csv
from walkgen.planner.replan import replan_walk
from walkgen.validation import ReplayOptions, ValidationResult, validate_plan_table
from walkgen.validation.perturbations import Perturbation, check_one_replay, checked_seed

WalkLike = "str | os.PathLike | WalkDescription | Mapping | None"


def walk_description(walk: WalkLike = None, **overrides) -> WalkDescription:
    """A :class:`~walkgen.planner.WalkDescription` from any of the accepted forms.

    ``walk``: None (the default robot's default walk: the paper's), a path to a walk TOML file,
    a mapping of walk keys (as in the TOML file), or a WalkDescription. ``overrides`` (walk
    keys, e.g. ``steps=10``, or ``commands=[{"vx": 0.2}], duration=4.0``: a walk on velocity
    commands, :mod:`walkgen.planner.commands`; None values ignored) win over it.
    """
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if walk is None:
        return WalkDescription.from_mapping(overrides, source="walkgen.plan()")
    if isinstance(walk, WalkDescription):
        return WalkDescription.from_mapping({**walk.to_dict(), **overrides}, source="walkgen.plan()")
    if isinstance(walk, (str, os.PathLike)):
        return WalkDescription.from_toml(walk, **overrides)
    if isinstance(walk, Mapping):
        return WalkDescription.from_mapping({**walk, **overrides}, source="walkgen.plan()")
    raise ConfigError(f"walkgen.plan(): a walk is a TOML path, a mapping or a WalkDescription, not "
                      f"{type(walk).__name__}")


def plan(walk: WalkLike = None, method: str = "bvp", *, progress: Callable[[str], None] | None = None,
         horizon: int | None = None, **overrides) -> Plan:
    """Plan a walk by the DAE method (``method="bvp"``, the default; see
    :func:`walkgen.planner.plan_walk` for the others) and return the :class:`~walkgen.planner.Plan`.

    ``walk`` and ``overrides`` as in :func:`walk_description`. ``progress``, if given, receives
    one line per Newton iteration. ``horizon``: plan by receding horizons of that many footsteps,
    for long walks (:mod:`walkgen.planner.receding`; ``docs/long-walks.md``).
    """
    return plan_walk(walk_description(walk, **overrides), method, progress=progress, horizon=horizon)


def validate(plan: Plan | PlanTable | str | os.PathLike, options: ReplayOptions | None = None, *,
             progress: Callable[[str], None] | None = None, perturbations=(), seed: int | None = None,
             **option_overrides) -> ValidationResult:
    """Replay a plan in MuJoCo with foot contact and judge it (walked / off the plan / fell).

    ``plan``: a :class:`~walkgen.planner.Plan` (in memory: nothing is written), a table read by
    :func:`read_plan`, or the path of a ``plan.csv``. ``options`` or keyword overrides of
    :class:`~walkgen.validation.ReplayOptions` (e.g. ``feedforward=False``, ``kp=2000``).
    ``perturbations``: what a sweep file's perturbation tables give, for this one replay: each a
    :class:`~walkgen.validation.perturbations.Perturbation` or a mapping with its ``kind`` and
    parameters (e.g. ``{"kind": "push", "impulse": 30, "direction": "forward", "step": 2}``);
    ``seed``: of what they draw at random (sensor noise; None: 0). A perturbation that would do
    nothing is refused: sensor noise without the stabilizer, a seed with nothing drawn at random.
    """
    if options is not None and not isinstance(options, ReplayOptions):  # (its .stabilizer read: AttributeError)
        raise ConfigError(f"walkgen.validate(): options is a ReplayOptions or None (or give the options as "
                          f"keywords: kp=2000), got {describe(options)}")
    if isinstance(perturbations, (Mapping, Perturbation, str)):
        raise ConfigError(f"walkgen.validate(): perturbations is a list of perturbations (each a Perturbation or "
                          f"a mapping with its 'kind'), got one {type(perturbations).__name__}: put it in a list")
    if perturbations is not None and not isinstance(perturbations, (list, tuple)):  # (a number: "not iterable",
        # TypeError; an array: no truth value, ValueError)
        raise ConfigError(f"walkgen.validate(): perturbations is a list of perturbations (each a Perturbation or "
                          f"a mapping with its 'kind'), got {describe(perturbations)}")
    perturbations = [_perturbation(p, n) for n, p in enumerate(perturbations or (), start=1)]
    if seed is not None:
        seed = checked_seed(seed, "walkgen.validate(): seed")
    if option_overrides:
        known = {f.name for f in fields(ReplayOptions)}
        unknown = sorted(str(k) for k in option_overrides if k not in known)
        if unknown:
            raise ConfigError(f"walkgen.validate(): unknown replay option {', '.join(map(repr, unknown))}; the "
                              f"options are {', '.join(sorted(known))} (and perturbations, seed, progress)")
        try:
            options = replace(options or ReplayOptions(), **option_overrides)
        except TypeError as exc:
            raise ConfigError(f"walkgen.validate(): {exc}") from None
    check_one_replay(perturbations, (options or ReplayOptions()).stabilizer not in (None, False), seed is not None)
    if isinstance(plan, Plan):
        table = plan.to_table()
    elif isinstance(plan, PlanTable):
        table = plan
    else:
        table = read_plan_csv(plan)
    return validate_plan_table(table, options, progress, perturbations=perturbations, seed=seed or 0)


def _perturbation(p, n: int) -> Perturbation:
    if isinstance(p, Perturbation):
        return p
    if not isinstance(p, Mapping) or "kind" not in p:
        raise ConfigError(f"walkgen.validate(): perturbation {n} is a Perturbation or a mapping with its 'kind', "
                          f"not {p!r}")
    return Perturbation.from_dict(p, f"walkgen.validate(): perturbation {n}")


def read_plan(path: str | os.PathLike) -> PlanTable:
    """Read a ``plan.csv`` (and the ``plan.json`` beside it, checked to belong to it)."""
    return read_plan_csv(path)


def replan(plan: Plan | PlanTable | str | os.PathLike, t: float, state=None, footsteps=None, *,
           horizon: int | None = None, settle: float | None = None, warm_start: bool = True,
           latency: float = 0.0, capture_retries: int | None = None, joint_limit_margin: float | None = None,
           progress: Callable[[str], None] | None = None, **unknown) -> Plan:
    """A new plan from time ``t`` of ``plan`` on, from ``state`` over ``footsteps``, ending at rest
    (:func:`walkgen.planner.replan.replan_walk`; ``docs/replanning.md``).

    ``plan``: a :class:`~walkgen.planner.Plan`, a table read by :func:`read_plan`, or the path of a
    ``plan.csv`` (with its ``plan.json``). ``state``: None (the plan's own at t), a
    :class:`~walkgen.planner.replan.RobotState`, a (q, v) pair or a mapping with ``q`` and ``v``.
    ``footsteps``: None (the plan's remaining ones) or a list of
    :class:`~walkgen.planner.Footstep` or of mappings with the TOML ``[[footstep]]`` keys, starting
    with the swing under way (single support) or the next one. ``horizon``: plan only the next
    that many footsteps, then stop (the others are kept in ``meta["replan"]`` for the next replan),
    standing ``settle`` seconds at the end (default: the walk's ``stand_after``).
    ``warm_start=False`` starts Newton from the pendulum instead of ``plan``'s configurations.
    ``latency`` [s]: the new plan takes effect this long after ``t`` (a controller's compute time,
    the old plan followed until then): a swing under way is moved or retimed only from then on.
    ``capture_retries``: how many times the capture rule chooses again when the exact solve finds
    its choice blocked (None: the planner's default, ``MAX_BLOCKED_CHOICES``).
    ``joint_limit_margin`` [rad, or m]: how far inside its limits a planned joint must stay (None:
    a plan's 0.01 rad; the replanning loop's replans use 0).
    """
    if unknown:
        known = [n for n in inspect.signature(replan).parameters if n not in ("unknown",)]
        raise ConfigError(f"walkgen.replan(): unknown option {', '.join(map(repr, sorted(map(str, unknown))))}; "
                          f"the options are {', '.join(known)}")
    if not isinstance(plan, (Plan, PlanTable)):
        if not isinstance(plan, (str, os.PathLike)):
            raise ConfigError(f"walkgen.replan(): a plan is a Plan, a PlanTable or a plan.csv path, not "
                              f"{type(plan).__name__}")
        plan = read_plan_csv(plan)
    if not isinstance(warm_start, bool):
        raise ConfigError(f"walkgen.replan(): warm_start is True or False, got {warm_start!r}")
    return replan_walk(plan, t, state, footsteps, horizon=horizon, settle=settle, warm_start=warm_start,
                       latency=latency, capture_retries=capture_retries, joint_limit_margin=joint_limit_margin,
                       progress=progress)


def dataset(spec, out_dir: str | os.PathLike = "dataset", *, jobs: int | None = None, ray: str | None = None,
            max_entries: int | None = None, retry_failed: bool = False, progress: bool = False):
    """Plan a grid of velocity commands into a folder of reference motions
    (:mod:`walkgen.planner.dataset`, ``docs/dataset.md``) and return the
    :class:`~walkgen.planner.dataset.DatasetRun`.

    ``spec``: a dataset file path, a mapping of its keys or a
    :class:`~walkgen.planner.dataset.DatasetDescription`; every entry is checked before any is
    planned. ``jobs`` processes at a time (default: every core), or ``ray="auto"`` / an address
    for Ray tasks; ``max_entries`` new entries at most; ``retry_failed`` plans the failed ones
    again; ``progress`` shows a progress bar. Resumes from the folder's ``entries.jsonl``."""
    if not isinstance(retry_failed, bool) or not isinstance(progress, bool):
        raise ConfigError(f"walkgen.dataset(): retry_failed and progress are True or False, got "
                          f"{retry_failed!r}, {progress!r}")
    if ray is not None and not isinstance(ray, str):
        raise ConfigError(f"walkgen.dataset(): ray is an address ('auto', 'HOST:PORT'), got {ray!r}")
    checked = load_dataset(spec)
    return run_dataset(checked, check_output_dir(out_dir), jobs=jobs, ray_address=ray, max_entries=max_entries,
                       retry_failed=retry_failed, show_progress=progress)
