"""One root exception for the whole project, and its user-facing subclasses.

The command line turns a :class:`WalkgenError` into a one-paragraph message and an exit code:
``exit_code = 2`` for bad input (the user can fix it), ``1`` for a computation that ran and
failed (a diverging integration, a solver that did not converge).
"""

from __future__ import annotations


class WalkgenError(Exception):
    """Root of every error this project raises on purpose."""

    exit_code: int = 2


class ConfigError(WalkgenError):
    """A malformed walk description: unknown key, wrong type, non-positive duration."""


class UnreachableStepError(WalkgenError):
    """A footstep that the legs cannot reach at the prescribed base height."""

    def __init__(self, message: str, step: int, excess: float):
        super().__init__(message)
        self.step = step  #: 1-based index of the offending step
        self.excess = excess  #: how far out of reach [m]


class JointLimitError(WalkgenError):
    """A plan that takes a joint beyond its position (or velocity) limit: refused, never a success."""

    def __init__(self, message: str, joint: str, time: float, excess: float):
        super().__init__(message)
        self.joint = joint  #: the joint's name
        self.time = time  #: [s] when it goes furthest beyond
        self.excess = excess  #: [rad, m, rad/s or m/s] by how much


class RobotFileError(ConfigError):
    """A robot description (TOML) that cannot be used: a missing key, frame, joint or file."""


class PlanFileError(WalkgenError):
    """A plan file that cannot be used: missing, missing columns, non-uniform time."""


class OutputError(WalkgenError):
    """An output location that cannot be written: a file where a folder is needed, no permission."""


class ResourceError(WalkgenError):
    """A computation refused before it starts because it would not fit (memory), with the estimate."""


class ConvergenceError(WalkgenError):
    """An iterative solver that stopped before reaching its tolerance."""

    exit_code = 1

    def __init__(self, message: str, iterations: int, residual: float, reach: tuple | None = None,
                 at: float | None = None):
        super().__init__(message)
        self.iterations = iterations
        self.residual = residual  #: last residual norm, in the solver's units
        #: (time [s], cause) when the last step was blocked by a leg out of reach, else None
        self.reach = reach
        self.at = at  #: [s] where the residual was largest, when the solver knows it


class DivergenceError(WalkgenError):
    """A forward integration that ran away (the ZMP equation's unstable mode)."""

    exit_code = 1

    def __init__(self, message: str, time: float, cause: str, partial=None):
        super().__init__(message)
        self.time = time  #: time at which divergence was detected [s]
        self.cause = cause
        self.partial = partial  #: the plan up to the last good sample, if any


class ReplanError(ConfigError):
    """A replanning request that cannot be met as asked: a time outside the plan, a state of the
    wrong size or off the prescribed motions, a footstep already made, a swing under way retimed."""


class NotCapturableError(WalkgenError):
    """A state no allowed change can bring to rest: its divergent component of motion (DCM) is
    farther from the plan's than the ZMP can shift inside the support polygon plus what a step
    within reach can add."""

    exit_code = 1

    def __init__(self, message: str, time: float, dcm_offset, needed_step=None):
        super().__init__(message)
        self.time = time  #: [s] the junction
        self.dcm_offset = dcm_offset  #: (n_i,) [m] DCM offset to absorb, x (and y)
        #: (n_i,) [m] the move of the next footstep it would take, None if no footstep remains
        self.needed_step = needed_step
