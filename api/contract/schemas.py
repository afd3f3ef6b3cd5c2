"""The public contract (docs/contract.md) as pydantic models: the only place pydantic is used.

Every model forbids unknown fields and bounds every number; the union types are discriminated by
their single key (``points``, ``polygon``, ``elementary``, ``macroscopic``, ``mobius``) so an
error names the one field that is wrong instead of listing every alternative.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag

from planner.validation import MAX_ROBOTS

CONTRACT_VERSION = "1.0.0"

Coord = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6)]
Point = Annotated[list[Coord], Field(min_length=2, max_length=2)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
AngleDeg = Annotated[float, Field(allow_inf_nan=False, ge=-36000, le=36000)]


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PointsSpec(Model):
    points: Annotated[list[Point], Field(min_length=2, max_length=MAX_ROBOTS)]


class PolygonParams(Model):
    n: Annotated[int, Field(ge=2, le=MAX_ROBOTS, description="number of robots (vertices)")]
    radius: Annotated[Positive, Field(le=1e5, description="formation radius r (m)")]
    elongation: Annotated[Positive, Field(le=1e3, description="e; s_x = r*e, s_y = r/e")] = 1.0
    orientation_deg: AngleDeg = 0.0
    centroid: Point = [0.0, 0.0]
    theta_deg: Annotated[float, Field(gt=0, le=360, allow_inf_nan=False)] | None = Field(
        default=None, description="angular separation; 360/n when absent"
    )


class PolygonSpec(Model):
    polygon: PolygonParams


class ElementaryParams(Model):
    rotate_deg: AngleDeg = 0.0
    about: Literal["centroid"] | Annotated[int, Field(ge=0)] = "centroid"
    translate: Point = [0.0, 0.0]


class ElementarySpec(Model):
    elementary: ElementaryParams


class MacroscopicParams(Model):
    rotation_deg: AngleDeg | Literal["auto"] = "auto"
    shaping_radii: Annotated[
        list[Annotated[float, Field(ge=0, le=1e5, allow_inf_nan=False)] | Literal["auto"]],
        Field(
            min_length=2,
            max_length=2,
            description=(
                "target (s_x, s_y) in m; s_x may be 'auto': the smallest inflation that keeps "
                "every pair 2R(1 + 0.25) apart through the deflation"
            ),
            examples=[[1.5, 0.0], ["auto", 0.0]],
        ),
    ]
    corrective_rotation: AngleDeg | Literal["auto", "none"] = Field(
        default="auto", description="degrees, 'auto' (maximise the smallest gap) or 'none'"
    )


class MacroscopicSpec(Model):
    macroscopic: MacroscopicParams


ComplexNumber = Annotated[
    list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)
]


class Coefficients(Model):
    a: ComplexNumber
    b: ComplexNumber
    c: ComplexNumber
    d: ComplexNumber


class MobiusParams(Model):
    map: Literal["circle_to_line", "line_to_circle", "reciprocal", "custom"] = "circle_to_line"
    variant: Literal["exact", "paper"] = "exact"
    magnification: Annotated[float, Field(gt=0, le=1e4, allow_inf_nan=False)] | Literal["auto"] = (
        "auto"
    )
    coefficients: Coefficients | None = None
    line_offset: Annotated[float, Field(allow_inf_nan=False, ge=-1e3, le=1e3)] = 1.0
    margin: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] = 0.25
    line_angle_deg: AngleDeg | None = Field(
        default=None,
        description=(
            "circle_to_line: direction of the line (default horizontal); the pole is put mid-gap "
            "as nearly perpendicular to it as the gaps allow"
        ),
    )


class MobiusSpec(Model):
    mobius: MobiusParams


def _single_key(value: Any) -> str | None:
    if isinstance(value, dict):
        keys = list(value)
        return keys[0] if len(keys) == 1 else None
    for tag in ("points", "polygon", "elementary", "macroscopic", "mobius"):
        if hasattr(value, tag):
            return tag
    return None


Start = Annotated[
    Annotated[PointsSpec, Tag("points")] | Annotated[PolygonSpec, Tag("polygon")],
    Discriminator(_single_key),
]
Target = Annotated[
    Annotated[PointsSpec, Tag("points")]
    | Annotated[PolygonSpec, Tag("polygon")]
    | Annotated[ElementarySpec, Tag("elementary")]
    | Annotated[MacroscopicSpec, Tag("macroscopic")]
    | Annotated[MobiusSpec, Tag("mobius")],
    Discriminator(_single_key),
]


class RobotSpec(Model):
    radius: Annotated[Positive, Field(le=1e3)] = 0.1
    max_speed: Annotated[Positive, Field(le=1e3)] = 1.0
    max_accel: Annotated[Positive, Field(le=1e4)] = 2.0


class ObstacleSpec(Model):
    polygon: Annotated[list[Point], Field(min_length=3, max_length=1000)]


class PlannerSpec(Model):
    assignment: Literal["keep", "min_sum", "bottleneck"] | None = None
    method: Literal[
        "auto", "identity", "formation", "straight", "lanes", "timing", "scp", "nlp"
    ] = "auto"
    time_limit_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 10.0
    refine: bool = Field(
        default=False,
        description=(
            "after the first certified plan, spend the rest of time_limit_s shortening it: by "
            "SCP warm-started from it, or for method 1's own path by retiming its waypoints"
        ),
    )


REQUEST_EXAMPLE: dict[str, Any] = {
    "start": {
        "polygon": {
            "n": 6,
            "radius": 1.0,
            "elongation": 1.0,
            "orientation_deg": 0.0,
            "centroid": [0, 0],
        }
    },
    "target": {"mobius": {"map": "circle_to_line", "variant": "exact", "magnification": "auto"}},
    "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
    "obstacles": [],
    "planner": {"assignment": "keep", "method": "auto", "time_limit_s": 10.0},
}


class TransformRequest(Model):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [REQUEST_EXAMPLE]})

    start: Start
    target: Target
    robot: RobotSpec = RobotSpec()
    obstacles: Annotated[list[ObstacleSpec], Field(max_length=1000)] = []
    planner: PlannerSpec = PlannerSpec()


class BatchLine(TransformRequest):
    """A batch input line: a request with an ``id``."""

    id: str | None = None


class SolverReport(BaseModel):
    method: str
    iterations: int = 0
    solve_time_s: float = 0.0
    solver_status: str | None = None
    attempts: list[list[str]] = []


PLAN_EXAMPLE: dict[str, Any] = {
    "status": "ok",
    "reason": None,
    "case": 3,
    "goals": [[0.0, 2.0], [1.0, 2.0]],
    "assignment": [0, 1],
    "times": [0.0, 0.1, 0.2],
    "waypoints": [[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.1], [1.0, 0.1]], [[0.0, 0.2], [1.0, 0.2]]],
    "metrics": {
        "makespan": 2.4,
        "path_length_sum": 4.0,
        "min_separation": 1.0,
        "makespan_lower_bound": 2.0,
    },
    "validation": {
        "ok": True,
        "min_separation": 1.0,
        "max_speed": 1.0,
        "max_accel": 2.0,
        "tracking_error": 0.001,
    },
    "solver": {"method": "straight", "iterations": 1, "solve_time_s": 0.002},
}


class PlanResponse(BaseModel):
    """A plan (docs/contract.md); ``formation goals`` prints it without ``times`` and
    ``waypoints``."""

    model_config = ConfigDict(json_schema_extra={"examples": [PLAN_EXAMPLE]})

    id: str | None = None
    status: str
    reason: str | None = None
    field: str | None = Field(default=None, description="the request field a non-ok status blames")
    case: int | None = None
    goals: list[list[float]] | None = None
    assignment: list[int] | None = None
    assignment_method: str | None = None
    times: list[float] | None = None
    waypoints: list[list[list[float]]] | None = None
    metrics: dict[str, float | None] = {}
    validation: dict[str, Any] | None = None
    certificate: dict[str, Any] | None = None
    solver: SolverReport | None = None
    details: dict[str, Any] = {}


# --- Service-only models (POST /formations, POST /validate, GET /healthz, GET /version, errors) ---


class FormationSecondary(BaseModel):
    """Secondary primitives of a polygonal formation (docs/model.md section 1)."""

    shaping_radii: list[float] = Field(description="(s_x, s_y) = (r*e, r/e) in m")
    axis_ratio: float = Field(description="s_x / s_y (= e**2)")
    angular_separation: float = Field(description="theta in rad")
    neighbour_distances: list[float] = Field(description="d_i = |p_{i+1} - p_i| in m, shape (n,)")
    regular: bool


FORMATION_EXAMPLE: dict[str, Any] = {
    "n": 4,
    "positions": [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]],
    "secondary": {
        "shaping_radii": [1.0, 1.0],
        "axis_ratio": 1.0,
        "angular_separation": 1.5707963267948966,
        "neighbour_distances": [1.4142135623730951] * 4,
        "regular": True,
    },
}


class FormationResponse(BaseModel):
    """Robot positions of a polygon, shape (n, 2) m, and its secondary primitives."""

    model_config = ConfigDict(json_schema_extra={"examples": [FORMATION_EXAMPLE]})

    n: int
    positions: list[list[float]]
    secondary: FormationSecondary


class PlanInput(Model):
    """A plan to check: ``times`` (K+1,) s, ``waypoints`` (K+1, N, 2) m, ``goals`` (N, 2) m
    (the last waypoint row when absent)."""

    times: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2)]
    waypoints: Annotated[list[Annotated[list[Point], Field(min_length=2)]], Field(min_length=2)]
    goals: Annotated[list[Point], Field(min_length=2)] | None = None


VALIDATE_EXAMPLE: dict[str, Any] = {
    "request": {
        "start": {"points": [[0.0, 0.0], [1.0, 0.0]]},
        "target": {"points": [[0.0, 2.0], [1.0, 2.0]]},
        "robot": {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0},
    },
    "plan": {
        "times": [0.0, 1.0, 2.0, 3.0],
        "waypoints": [
            [[0.0, 0.0], [1.0, 0.0]],
            [[0.0, 0.25], [1.0, 0.25]],
            [[0.0, 1.75], [1.0, 1.75]],
            [[0.0, 2.0], [1.0, 2.0]],
        ],
        "goals": [[0.0, 2.0], [1.0, 2.0]],
    },
}


class ValidateRequest(Model):
    """A request and a plan for it; the service simulates and certifies the plan."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [VALIDATE_EXAMPLE]})

    request: TransformRequest
    plan: PlanInput


class ValidationResponse(BaseModel):
    """The integrator's report (sim.integrator.ValidationReport) plus the exact certificate."""

    model_config = ConfigDict(extra="allow")

    ok: bool
    violations: list[str] = []
    certificate: dict[str, Any]


class HealthResponse(BaseModel):
    status: Literal["ok"] = "ok"
    pool_size: int


class VersionResponse(BaseModel):
    version: str = Field(description="package version of formation-planner")
    contract_version: str = Field(description="version of this contract (openapi/openapi.json)")
    planners: list[str] = Field(description="trajectory planners, in the order 'auto' tries them")


# --- /jobs ---------------------------------------------------------------------------------


class JobCreated(BaseModel):
    """A queued job: poll ``GET /jobs/{id}``."""

    id: str
    status: str
    total: int


class JobStatus(BaseModel):
    """Progress of a job: ``status`` queued, running, done or failed; ``counts`` per result
    status so far."""

    id: str
    status: str
    total: int
    done: int
    counts: dict[str, int]
    created: float
    updated: float
    error: str | None = None


class FieldError(BaseModel):
    field: str = Field(description="where, e.g. start.points[1][0]")
    reason: str


class ProblemDetails(BaseModel):
    """An error (RFC 9457, media type application/problem+json)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "type": "https://formation-planner.invalid/problems/invalid-input",
                    "title": "Invalid request",
                    "status": 422,
                    "detail": "robot.radius: Input should be greater than 0",
                    "errors": [
                        {"field": "robot.radius", "reason": "Input should be greater than 0"}
                    ],
                }
            ]
        }
    )

    type: str
    title: str
    status: int
    detail: str
    errors: list[FieldError] = []
