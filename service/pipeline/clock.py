"""A request's time: the milliseconds each stage took, lap by lap."""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class Clock:
    """Milliseconds spent in each stage of a request, lap by lap."""

    marks: dict[str, float] = field(default_factory=dict)
    t: float = field(default_factory=time.perf_counter)
    since: float = field(default_factory=time.monotonic)  # when the body was in: the time budget runs from it

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.marks[stage] = self.marks.get(stage, 0.0) + (now - self.t) * 1e3
        self.t = now

    def elapsed_ms(self) -> dict[str, float]:
        """Each stage's milliseconds, rounded, and their total: ``diagnostics.elapsed_ms``."""
        marks = {k: round(v, 3) for k, v in self.marks.items()}
        return {**marks, "total": round(sum(marks.values()), 3)}


COVERS = "fetching stored obstacles, placing the request in the working plane, solving and drawing"


@dataclass(frozen=True)
class TimeBudget:
    """A request's time budget, set once when its body is parsed.

    It runs from ``start`` (a ``time.monotonic()`` instant: when the body was
    in, so that its JSON parse is spent from it too) for ``ms`` milliseconds,
    and covers every stage (:data:`COVERS`); the core's sweep loop stops at
    :attr:`deadline`."""

    start: float
    ms: int

    @classmethod
    def asked(
        cls,
        ms: int | None,
        default_ms: int,
        max_ms: int,
        within: TimeBudget | None = None,
        since: float | None = None,
    ) -> TimeBudget:
        """The budget of a request that asked for ``ms`` (None: the default), from ``since`` (its
        body in; None: now), capped by the maximum and, for a batch's route, by what is left of
        the batch's own budget."""
        now = time.monotonic() if since is None else since
        ms = min(default_ms if ms is None else ms, max_ms)
        if within is not None:
            ms = max(1, min(ms, within.left_ms(now)))
        return cls(now, ms)

    @property
    def deadline(self) -> float:
        return self.start + self.ms / 1e3

    def left_ms(self, now: float | None = None) -> int:
        return int((self.deadline - (time.monotonic() if now is None else now)) * 1e3)

    def expired(self) -> bool:
        return time.monotonic() >= self.deadline
