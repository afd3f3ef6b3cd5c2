"""Service configuration from the environment (``FORMATION_*``), with embedded defaults so that
``formation serve`` needs nothing else. Handlers receive it through the :data:`SettingsDep`
dependency (:func:`current_settings`), which tests override with
``app.dependency_overrides[current_settings]``."""

from __future__ import annotations

import os
from functools import lru_cache
from typing import Annotated

from fastapi import Depends, Request
from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from api.contract.schemas import TransformRequest, robot_count
from api.pipeline.answer_size import DEFAULT_MAX_ANSWER_POSITIONS
from api.pipeline.deadline import REQUEST_GRACE_S
from api.pipeline.errors import LimitExceededError


def _cpu_count() -> int:
    return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Limits and sizes of the service; every field can be set as ``FORMATION_<NAME>``."""

    model_config = SettingsConfigDict(env_prefix="FORMATION_", extra="ignore")

    max_robots: int = Field(
        default=1000, ge=2, description="largest swarm (start/target/polygon n)"
    )
    max_time_limit_s: float = Field(
        default=60.0, gt=0, description="longest planner.time_limit_s a request may ask for (s)"
    )
    max_body_bytes: int = Field(default=5 * 1024 * 1024, ge=1024, description="largest body (B)")
    # Read where the answer is made (api.pipeline.answer_size, also in the CLI); listed here so
    # the service's settings say it.
    max_answer_positions: int = Field(
        default=DEFAULT_MAX_ANSWER_POSITIONS,
        ge=1000,
        description="robot positions (rows x robots) one answer may sample: a smooth plan's "
        "waypoints, /export's samples.csv",
    )
    pool_size: int = Field(
        default_factory=_cpu_count, ge=1, description="planning processes per server worker"
    )
    request_grace_s: float = Field(
        default=REQUEST_GRACE_S,
        ge=0,
        description="extra wall-clock time past time_limit_s before answering",
    )
    validate_time_limit_s: float = Field(
        default=60.0, gt=0, description="wall-clock limit of POST /validate and /formations (s)"
    )
    queue_wait_s: float = Field(
        default=30.0, gt=0, description="longest wait for a free planning process (s), then 503"
    )
    # The service under load, at the door and at the end (issue: a bounded service).
    max_in_flight: int = Field(
        default=64, ge=1, description="requests being answered at once; past it 503 Retry-After"
    )
    # Slow or oversized clients (issue 23): read by the HTTP protocol and the body middleware.
    max_connections: int = Field(
        default=256, ge=1, description="open connections at once; past it 503 Retry-After"
    )
    max_header_bytes: int = Field(
        default=64 * 1024, ge=1024, description="largest request line and headers (B); then 431"
    )
    header_timeout_s: float = Field(
        default=10.0, gt=0, description="time for the request line and headers to arrive (s)"
    )
    body_timeout_s: float = Field(
        default=30.0, gt=0, description="time for a body to arrive after its headers (s); 408"
    )
    max_buffered_body_bytes: int = Field(
        default=64 * 1024 * 1024,
        ge=1024,
        description="bodies held at once over all requests (B); past it 503 Retry-After",
    )
    shutdown_grace_s: float = Field(
        default=10.0, ge=0, description="on SIGTERM, how long work in flight may take to finish"
    )
    api_tokens: str = Field(
        default="",
        description="comma-separated bearer tokens; when set, every route but "
        "/healthz and the docs requires one",
    )
    cors_origins: str = Field(
        default="", description="comma-separated origins allowed cross-site (none by default)"
    )

    def tokens(self) -> tuple[str, ...]:
        """The accepted bearer tokens (empty: no authentication)."""
        return tuple(t.strip() for t in self.api_tokens.split(",") if t.strip())

    def origins(self) -> list[str]:
        """Origins CORS allows (empty: CORS off)."""
        return [o.strip() for o in self.cors_origins.split(",") if o.strip()]

    jobs_dir: str = Field(default=".formation-jobs", description="where batch jobs are stored")
    jobs_max_requests: int = Field(default=10_000, ge=1, description="requests per job")
    # Bounds of the job queue (shared by every server process on one jobs_dir).
    max_queued_jobs: int = Field(
        default=100, ge=1, description="unfinished jobs at once; past it POST /jobs answers 429"
    )
    max_queued_requests: int = Field(
        default=50_000, ge=1, description="requests not yet planned, over all jobs; then 429"
    )
    jobs_ttl_s: float = Field(
        default=86_400.0, gt=0, description="a finished job and its results are deleted after (s)"
    )
    jobs_lease_s: float = Field(
        default=30.0, gt=0, description="a dead server's claimed requests are run again after (s)"
    )


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings, read from the environment once."""
    return Settings()


async def current_settings(request: Request) -> Settings:
    """The dependency: the settings the app was made with (``app.state.settings``), else the
    process-wide ones. A coroutine, so FastAPI calls it on the event loop, not in a thread."""
    settings = getattr(request.app.state, "settings", None)
    return settings if isinstance(settings, Settings) else get_settings()


SettingsDep = Annotated[Settings, Depends(current_settings)]


def enforce_robot_limit(n: int, field: str, settings: Settings) -> None:
    """Raise LimitExceededError if ``n`` robots is past ``settings.max_robots``."""
    if n > settings.max_robots:
        raise LimitExceededError(
            field, f"at most {settings.max_robots} robots (FORMATION_MAX_ROBOTS), got {n}"
        )


def enforce_limits(
    request: TransformRequest, settings: Settings, prefix: str = ""
) -> TransformRequest:
    """Raise LimitExceededError naming the field and the limit (robots, time limit); return the
    request the service plans.

    A request that leaves ``planner.time_limit_s`` out gets the default clamped to the configured
    maximum, rather than an error for a value it never asked for: the returned request is then
    a copy with that limit (the parsed request itself is never changed)."""
    for name in ("start", "target"):
        counted = robot_count(getattr(request, name))
        if counted is not None:
            enforce_robot_limit(counted[1], f"{prefix}{name}.{counted[0]}", settings)
    limit = request.planner.time_limit_s
    if "time_limit_s" not in request.planner.model_fields_set:
        if limit <= settings.max_time_limit_s:
            return request
        clamped = settings.max_time_limit_s
        planner = request.planner.model_copy(update={"time_limit_s": clamped})
        return request.model_copy(update={"planner": planner})
    if limit > settings.max_time_limit_s:
        raise LimitExceededError(
            f"{prefix}planner.time_limit_s",
            f"at most {settings.max_time_limit_s:g} s (FORMATION_MAX_TIME_LIMIT_S), got {limit:g}",
        )
    return request
