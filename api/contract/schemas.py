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


#: Batch line and job request ids: at most this many characters from :data:`ID_CHARACTERS`
#: (they name result lines and rows in SQLite, and appear in logs).
ID_MAX_LENGTH = 128
ID_CHARACTERS = "letters, digits and . _ - :"
ID_CHARACTER_SET = r"[A-Za-z0-9._:-]"
ID_PATTERN = f"^{ID_CHARACTER_SET}+$"


class Model(BaseModel):
    """A request model: unknown fields refused, and strict types: a number is a JSON number (an
    integer is fine where a float is expected), a boolean is ``true`` or ``false``, never a
    string such as ``"0.1"`` or ``"yes"``."""

    model_config = ConfigDict(extra="forbid", strict=True)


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
    margin: Annotated[float, Field(ge=0, le=1e3, allow_inf_nan=False)] = Field(
        default=0.0,
        description=(
            "safety margin (m) for vehicles that do not follow the plan exactly: plans keep "
            "2(radius + margin) between robots and radius + margin from obstacles, certified so "
            "(`formation fly` reports the margin a quadrotor needs)"
        ),
    )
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
    smoothness: Literal["smooth", "linear"] = Field(
        default="smooth",
        description=(
            "'smooth': every ok plan carries a `trajectory` (piecewise polynomials, C1 at least, "
            "degree <= 7) certified on the curve itself and validated by tracking it; "
            "'linear': the waypoint plan only, linear between waypoints, no trajectory"
        ),
    )


class OutputSpec(Model):
    """How the plan is written out."""

    sample_dt: Annotated[float, Field(ge=1e-3, le=60, allow_inf_nan=False)] | None = Field(
        default=None,
        description=(
            "smooth plans: resample `waypoints` from the curves every sample_dt s at most (plus "
            "every breakpoint), finer where needed for them to certify as a linear plan (the "
            "step used is `details.smoothing.sample_dt`); default 0.05 s, or coarser for large "
            "plans so that about 100,000 positions are sampled (N robots times T / step), "
            "refined the same way"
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
    model_config = ConfigDict(
        extra="forbid", strict=True, json_schema_extra={"examples": [REQUEST_EXAMPLE]}
    )

    start: Start
    target: Target
    robot: RobotSpec = RobotSpec()
    obstacles: Annotated[list[ObstacleSpec], Field(max_length=1000)] = []
    planner: PlannerSpec = PlannerSpec()
    output: OutputSpec = OutputSpec()


class BatchLine(TransformRequest):
    """A batch input line: a request with an ``id``."""

    id: (
        Annotated[
            str,
            Field(
                min_length=1,
                max_length=ID_MAX_LENGTH,
                pattern=ID_PATTERN,
                description=f"at most {ID_MAX_LENGTH} {ID_CHARACTERS}",
            ),
        ]
        | None
    ) = None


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


#: Largest coefficient magnitude accepted in a trajectory (short septic pieces have large
#: high-order coefficients; anything finite this side of overflow in Horner's rule).
COEFFICIENT_BOUND = 1e30
Coefficient = Annotated[
    float, Field(allow_inf_nan=False, ge=-COEFFICIENT_BOUND, le=COEFFICIENT_BOUND)
]
TRAJECTORY_MAX_PIECES = 100_000


class TrajectorySpec(Model):
    """A smooth plan: N robots on shared pieces. Piece p lasts ``durations[p]`` s and starts at
    ``time_origin + sum(durations[:p])``; on it robot i is at
    ``x = sum_k coefficients[p][i][0][k] * tau**k``, ``y = sum_k coefficients[p][i][1][k] *
    tau**k`` for the local time tau in [0, durations[p]] (monomial basis, ascending, degree
    ``degree`` <= 7, so d+1 coefficients per axis). Before the first and after the last piece
    every robot rests. Shape: durations (P,), coefficients (P, N, 2, d+1)."""

    basis: Literal["monomial"] = Field(
        default="monomial", description="monomials in each piece's local time, ascending"
    )
    degree: Annotated[int, Field(ge=0, le=7, description="d: every axis has d+1 coefficients")]
    time_origin: Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6)] = Field(
        default=0.0, description="when piece 0 starts (s); the plan's times[0]"
    )
    durations: Annotated[
        list[Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]],
        Field(min_length=1, max_length=TRAJECTORY_MAX_PIECES, description="(P,) s"),
    ]
    coefficients: Annotated[
        list[
            Annotated[
                list[
                    Annotated[
                        list[Annotated[list[Coefficient], Field(min_length=1, max_length=8)]],
                        Field(min_length=2, max_length=2),
                    ]
                ],
                Field(min_length=1, max_length=MAX_ROBOTS),
            ]
        ],
        Field(
            min_length=1,
            max_length=TRAJECTORY_MAX_PIECES,
            description="(P, N, 2, d+1): piece, robot, axis (x, y), ascending coefficient",
        ),
    ]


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
    trajectory: TrajectorySpec | None = Field(
        default=None,
        description=(
            "smooth plans (planner.smoothness 'smooth', status ok): the curves themselves, from "
            "which `waypoints` are sampled at `times`; `certificate` and `validation` judge them"
        ),
    )
    metrics: dict[str, float | None] = {}
    validation: dict[str, Any] | None = None
    certificate: dict[str, Any] | None = None
    solver: SolverReport | None = None
    details: dict[str, Any] = {}
    queue_wait_s: float | None = Field(
        default=None, description="how long the request waited for a planning process (s)"
    )
    warnings: list[str] = Field(
        default=[], description="what to know about a valid plan, in words (e.g. a long line)"
    )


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
    (the last waypoint row when absent), and optionally the smooth ``trajectory`` they were
    sampled from: then the trajectory itself is certified and tracked."""

    times: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2)]
    waypoints: Annotated[list[Annotated[list[Point], Field(min_length=2)]], Field(min_length=2)]
    goals: Annotated[list[Point], Field(min_length=2)] | None = None
    trajectory: TrajectorySpec | None = None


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

    model_config = ConfigDict(
        extra="forbid", strict=True, json_schema_extra={"examples": [VALIDATE_EXAMPLE]}
    )

    request: TransformRequest
    plan: PlanInput


class ValidationResponse(BaseModel):
    """The integrator's report (sim.integrator.ValidationReport) plus the exact certificate."""

    model_config = ConfigDict(extra="allow")

    ok: bool
    violations: list[str] = []
    certificate: dict[str, Any]


class ExportRequest(Model):
    """A smooth plan (a plan response's ``times``, ``waypoints``, ``goals`` and ``trajectory``)
    to export."""

    plan: PlanInput
    format: Literal["crazyswarm", "csv", "json"] = Field(
        default="crazyswarm",
        description=(
            "'crazyswarm': one uav_trajectory CSV per robot (robot_000.csv, ...); 'csv': "
            "samples.csv (t, robot, x, y, vx, vy, ax, ay every dt); 'json': trajectory.json"
        ),
    )
    altitude: Annotated[float, Field(ge=-1e3, le=1e3, allow_inf_nan=False)] = Field(
        default=1.0, description="crazyswarm: the constant z (m)"
    )
    dt: Annotated[float, Field(ge=1e-3, le=60, allow_inf_nan=False)] = Field(
        default=0.1, description="csv: the sampling step (s)"
    )
    max_pieces: Annotated[int, Field(ge=1, le=TRAJECTORY_MAX_PIECES)] | None = Field(
        default=None,
        description=(
            "refit to at most this many pieces (a Crazyflie holds 31) and certify again; "
            "needs `request`"
        ),
    )
    request: TransformRequest | None = Field(
        default=None, description="the plan's request (robot limits, obstacles): for max_pieces"
    )


class ExportResponse(BaseModel):
    """The exported files, by name, as text."""

    format: str
    files: dict[str, str] = Field(description="file name -> its text")
    pieces: int = Field(description="pieces per robot in the files")
    makespan: float = Field(description="s")
    refit: bool = Field(description="whether the trajectory was refitted to max_pieces")
    certificate: dict[str, Any] | None = Field(
        default=None, description="the refitted trajectory's certificate (when refit)"
    )
    warnings: list[str] = []


# --- /fly ----------------------------------------------------------------------------------


class FlyRequest(Model):
    """A smooth plan to fly on a quadrotor model (rotorpy, the optional extra ``flight``)."""

    plan: PlanInput = Field(description="a plan response's times, waypoints, goals, trajectory")
    request: TransformRequest | None = Field(
        default=None,
        description=(
            "the plan's request: the robots' radius (and margin) and the obstacles; without it "
            "`radius` is needed and there are no obstacles"
        ),
    )
    radius: Annotated[Positive, Field(le=1e3)] | None = Field(
        default=None, description="the robots' radius R (m) when there is no request"
    )
    vehicle: Annotated[str, Field(min_length=1, max_length=64)] = Field(
        default="crazyflie", description="the vehicle model: 'crazyflie' (rotorpy's Crazyflie 2.x)"
    )
    altitude: Annotated[Positive, Field(le=100)] = Field(
        default=1.0, description="the constant flight height (m)"
    )


class FlownRobot(BaseModel):
    robot: int
    max_tracking_error: float = Field(description="largest 3-D distance from the reference (m)")
    final_tracking_error: float = Field(description="distance from the goal after settling (m)")
    max_tilt_deg: float = Field(description="largest tilt of the body from vertical (degrees)")
    saturated_fraction: float = Field(
        description="fraction of steps at which some rotor command was outside its speed range"
    )


class FlightResponse(BaseModel):
    """What the flown vehicles did. ``ok``: every pair kept 2R horizontally at every step (R
    the body's radius, without the margin), every vehicle R from every obstacle, and every
    vehicle ended within 5 cm of its goal."""

    ok: bool
    vehicle: str
    radius: float = Field(description="the body's radius R (m)")
    margin: float = Field(description="the margin the plan was made with (m)")
    altitude: float = Field(description="m")
    dt: float = Field(description="the simulation step (s)")
    flown_s: float = Field(description="simulated time: the makespan plus settling (s)")
    makespan: float = Field(description="s")
    max_tracking_error: float = Field(description="m, over every vehicle and step")
    per_robot: list[FlownRobot]
    min_separation: float = Field(description="smallest horizontal distance of two vehicles (m)")
    min_separation_over_2R: float
    separation_pair: list[int] = Field(description="the two robots of min_separation")
    separation_time: float = Field(description="when min_separation occurred (s)")
    min_clearance: float | None = Field(description="smallest obstacle clearance (m); null: none")
    recommended_margin: float = Field(
        description="robot.margin (m) to plan with so that these vehicles keep 2R: "
        "1.25 x max_tracking_error + 0.01, rounded up to the millimetre"
    )
    violations: list[str]
    compute_time_s: float = Field(description="wall time of the flight simulation (s)")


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
    finished: float | None = Field(default=None, description="when it finished (Unix time, s)")
    expires: float | None = Field(
        default=None, description="when it and its results are deleted (FORMATION_JOBS_TTL_S)"
    )


class JobList(BaseModel):
    """A page of jobs, newest first; pass ``next_cursor`` as ``cursor`` for the next page."""

    jobs: list[JobStatus]
    next_cursor: str | None = Field(default=None, description="null on the last page")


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


def robot_count(spec: object) -> tuple[str, int] | None:
    """(field, robots) of a start or target spec that fixes a number of robots, else None."""
    points = getattr(spec, "points", None)
    if points is not None:
        return "points", len(points)
    polygon = getattr(spec, "polygon", None)
    if polygon is not None and hasattr(polygon, "n"):
        return "polygon.n", int(polygon.n)
    return None
