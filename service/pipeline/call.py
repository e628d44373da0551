"""What a request's stages run with besides its body: settings, clock, progress, hang-up, stores."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..layers import Layers
from ..settings import Settings
from .clock import Clock, TimeBudget
from .local import Local
from .solve import Progress, Stop


@dataclass(frozen=True)
class Call:
    """What a solve runs with besides its body."""

    settings: Settings
    clock: Clock = field(default_factory=Clock)
    progress: Progress | None = None  # follows the solve
    stop: Stop | None = None  # true once the client hung up
    layers: Layers | None = None  # resolves references to stored obstacle layers
    shared: dict[str, Local] | None = None  # inline obstacles parsed once, for a batch or a plan
    within: TimeBudget | None = None  # what is left of a batch's budget bounds each route's
