"""walkgen: biped walking-pattern generation by the DAE method, validated in MuJoCo.

Data flows one way: ``models`` (robot descriptions) -> ``planner`` (gait references and the
DAE solver) -> ``validate`` (MuJoCo replay) -> ``viz`` (figures and Rerun recordings).
This package holds what all of them share (the root exception, atomic file output) and the
command line, which sits on top of everything.
"""

from walkgen.errors import (
    ConfigError,
    ConvergenceError,
    DivergenceError,
    PlanFileError,
    UnreachableStepError,
    WalkgenError,
)

__all__ = [
    "ConfigError",
    "ConvergenceError",
    "DivergenceError",
    "PlanFileError",
    "UnreachableStepError",
    "WalkgenError",
]
