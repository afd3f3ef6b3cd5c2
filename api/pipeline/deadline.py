"""The one deadline of a request: made once, where the request arrives (before it is parsed),
and handed to everything after, so ``planner.time_limit_s`` bounds the whole request, from
parsing to the encoded answer, in every entry point (the CLI, the service's planning process,
batch lines and jobs).

The service's queue wait is not part of it (bounded on its own, ``FORMATION_QUEUE_WAIT_S``); what
the server spent on a request before handing it to a planning process (reading and checking it)
is (``spent_s``). The planner watches the same instant as a ``time.monotonic()`` float
(:attr:`Deadline.at`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from planner.errors import TimeLimitError

#: Wall-clock allowance (s) past a request's time limit before its planning process is stopped
#: and the answer is ``time_limit``: the one default of the service's FORMATION_REQUEST_GRACE_S
#: and of batch lines and jobs.
REQUEST_GRACE_S = 5.0


@dataclass(frozen=True)
class Deadline:
    """``at`` is a ``time.monotonic()`` instant; ``limit_s`` the request's time limit (s)."""

    at: float
    limit_s: float

    @classmethod
    def since(cls, arrived: float, limit_s: float) -> Deadline:
        """The deadline of a request that arrived at ``arrived`` (``time.monotonic()``)."""
        return cls(arrived + limit_s, limit_s)

    @classmethod
    def start(cls, limit_s: float, spent_s: float = 0.0) -> Deadline:
        """A deadline ``limit_s`` from now, less ``spent_s`` already spent on the request."""
        return cls(time.monotonic() + limit_s - max(0.0, spent_s), limit_s)

    def left(self) -> float:
        """Seconds left (negative once it has passed)."""
        return self.at - time.monotonic()

    def check(self, what: str) -> None:
        """Raise TimeLimitError, saying ``what`` was under way, once the deadline has passed."""
        if time.monotonic() > self.at:
            raise TimeLimitError(
                f"the time limit of {self.limit_s:g} s ran out {what}; raise planner.time_limit_s"
            )


__all__ = ["REQUEST_GRACE_S", "Deadline"]
