"""Registry of robots: name -> how to build it. The planar paper biped is the default."""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

from walkgen.models.robot import Robot

DEFAULT_ROBOT = "paper_biped"


def _paper_biped() -> Robot:
    from walkgen.models.paper_biped import PAPER_BIPED
    from walkgen.models.robot import planar_robot

    return planar_robot(PAPER_BIPED)


def _talos() -> Robot:
    from walkgen.models.talos import talos_robot

    return talos_robot()


ROBOTS: dict[str, Callable[[], Robot]] = {
    "paper_biped": _paper_biped,
    "talos": _talos,
}


@lru_cache(maxsize=None)
def load_robot(name: str = DEFAULT_ROBOT) -> Robot:
    """Build a registered robot by name; unknown names list the valid ones."""
    from walkgen.errors import ConfigError

    try:
        factory = ROBOTS[name]
    except KeyError:
        raise ConfigError(f"unknown robot {name!r}; valid robots: {', '.join(sorted(ROBOTS))}") from None
    return factory()
