"""One exception hierarchy for the planner core.

Bad input raises :class:`InvalidInputError` (naming the offending field); an infeasible instance
is normally an *answer* (a plan result with a status), but the pieces that cannot return a plan
(goal construction, a solver that crashes) raise :class:`InfeasibleError` or :class:`SolverError`.
The service maps these classes to HTTP codes in exactly one table (``api/pipeline/errors.py``).
"""

from __future__ import annotations


class PlannerError(Exception):
    """Root of every error the planner raises on purpose."""


class FieldError(PlannerError):
    """An error about one field of the input: ``field`` names where, ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        # Survive pickling across process pools: rebuild from (field, reason), not the message.
        return (type(self), (self.field, self.reason))


class InvalidInputError(FieldError, ValueError):
    """The input itself is wrong."""


class InfeasibleError(FieldError):
    """The request is well formed but no safe answer exists (e.g. goals closer than 2R)."""


class SolverError(PlannerError):
    """A numerical solver failed; ``solver_status`` is the solver's own status string."""

    def __init__(self, solver: str, solver_status: str, message: str = "") -> None:
        self.solver = solver
        self.solver_status = solver_status
        self.message = message
        super().__init__(message or f"{solver} failed with status {solver_status!r}")

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:
        return (type(self), (self.solver, self.solver_status, self.message))


class TimeLimitError(PlannerError):
    """The time limit ran out before any acceptable plan was found."""


class UnavailableError(PlannerError):
    """An optional part of the product is not installed; ``reason`` says how to get it."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)

    def __reduce__(self) -> tuple[type, tuple[str]]:
        return (type(self), (self.reason,))
