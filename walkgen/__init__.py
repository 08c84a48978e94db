"""walkgen: biped walking-pattern generation by the DAE method, validated in MuJoCo.

Data flows one way: ``models`` (robot descriptions) -> ``planner`` (gait references and the
DAE solver) -> ``validate`` (MuJoCo replay) -> ``viz`` (figures and Rerun recordings).
This package holds what all of them share at the bottom (the root exception, atomic file
output, the output files' names and checks), and on top of everything the Python API
(:mod:`walkgen.api`) and the command line (:mod:`walkgen.cli`).

The API is imported on first use, so ``import walkgen`` stays light::

    import walkgen
    plan = walkgen.plan("walk.toml")        # or None (the paper's walk), a dict, a WalkDescription
    result = walkgen.validate(plan)         # MuJoCo replay, in memory
    plan.write("out"); result.write("out")
"""

from walkgen.errors import (
    ConfigError,
    ConvergenceError,
    DivergenceError,
    JointLimitError,
    NotCapturableError,
    OutputError,
    PlanFileError,
    ReplanError,
    ResourceError,
    RobotFileError,
    UnreachableStepError,
    WalkgenError,
)

#: Names of the public API, imported from :mod:`walkgen.api` (and the planner and validation
#: packages) on first access.
_LAZY = {
    "plan": "walkgen.api", "validate": "walkgen.api", "read_plan": "walkgen.api",
    "walk_description": "walkgen.api", "replan": "walkgen.api", "RobotState": "walkgen.planner.replan",
    "Plan": "walkgen.planner", "WalkDescription": "walkgen.planner", "PlanTable": "walkgen.planner.plan",
    "ReplayOptions": "walkgen.validation", "ValidationResult": "walkgen.validation",
    "Command": "walkgen.planner.commands", "CommandSchedule": "walkgen.planner.commands",
    "dataset": "walkgen.api", "DatasetDescription": "walkgen.planner.dataset",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'walkgen' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    *_LAZY,
    "ConfigError",
    "ConvergenceError",
    "DivergenceError",
    "JointLimitError",
    "NotCapturableError",
    "OutputError",
    "PlanFileError",
    "ReplanError",
    "ResourceError",
    "RobotFileError",
    "UnreachableStepError",
    "WalkgenError",
]
