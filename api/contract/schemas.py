"""The public contract (docs/contract.md) as pydantic models: the only place pydantic is used.

Every model forbids unknown fields and bounds every number; the union types are discriminated by
their single key (``points``, ``polygon``, ``elementary``, ``macroscopic``, ``mobius``) so an
error names the one field that is wrong instead of listing every alternative.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag

from planner.validation import MAX_ROBOTS

CONTRACT_VERSION = "1.4.0"

Coord = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6)]
Point = Annotated[list[Coord], Field(min_length=2, max_length=2)]
#: A robot's position: [x, y] in the plane or [x, y, z] in space (z up); one request has one.
SpacePoint = Annotated[
    list[Coord],
    Field(min_length=2, max_length=3, description="[x, y] or [x, y, z] m (z up)"),
]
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
    points: Annotated[
        list[SpacePoint],
        Field(
            min_length=2,
            max_length=MAX_ROBOTS,
            description="rows of [x, y] (the plane) or of [x, y, z] (space), all alike",
        ),
    ]


def _single_key(value: Any) -> str | None:
    """The kind of a start or target: its one key (a spec model's one field)."""
    if isinstance(value, BaseModel):
        keys = list(type(value).model_fields)
    elif isinstance(value, dict):
        keys = list(value)
    else:
        return None
    return str(keys[0]) if len(keys) == 1 else None


class VerticalPlacementParams(Model):
    centroid_z: Coord = Field(description="the height (m) of the pattern's centroid")
    heading_deg: AngleDeg = Field(
        default=0.0,
        description="the direction the plane faces; the pattern's x runs horizontally across it",
    )


class AltitudePlacement(Model):
    altitude: Coord = Field(description="the horizontal plane's height z (m)")


class VerticalPlacement(Model):
    vertical: VerticalPlacementParams


Placement = Annotated[
    Annotated[AltitudePlacement, Tag("altitude")] | Annotated[VerticalPlacement, Tag("vertical")],
    Discriminator(_single_key),
]


class PolygonParams(Model):
    n: Annotated[int, Field(ge=2, le=MAX_ROBOTS, description="number of robots (vertices)")]
    radius: Annotated[Positive, Field(le=1e5, description="formation radius r (m)")]
    elongation: Annotated[Positive, Field(le=1e3, description="e; s_x = r*e, s_y = r/e")] = 1.0
    orientation_deg: AngleDeg = 0.0
    centroid: Point = [0.0, 0.0]
    theta_deg: Annotated[float, Field(gt=0, le=360, allow_inf_nan=False)] | None = Field(
        default=None, description="angular separation; 360/n when absent"
    )
    placement: Placement | None = Field(
        default=None,
        description=(
            "a start placed in space (3D): {'altitude': z}, the horizontal plane at z, or "
            "{'vertical': {'centroid_z': z, 'heading_deg': h}}, the vertical plane through the "
            "centroid facing h; the target acts in the pattern's own plane, placed alike"
        ),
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
    height: Annotated[Positive, Field(le=1e3)] | None = Field(
        default=None,
        description=(
            "3D: the vertical semi-axis H (m) of the robot's ellipsoid (default: radius); two "
            "robots are apart when ((dx^2 + dy^2) / (2R)^2 + dz^2 / (2H)^2) >= 1, R and H each "
            "with the margin added; planar requests do not use it"
        ),
    )
    max_speed: Annotated[Positive, Field(le=1e3)] = 1.0
    max_accel: Annotated[Positive, Field(le=1e4)] = 2.0


class ObstacleSpec(Model):
    polygon: Annotated[list[Point], Field(min_length=3, max_length=1000)]
    z_min: Coord | None = Field(
        default=None, description="3D: the prism's floor (m); none: unbounded below"
    )
    z_max: Coord | None = Field(
        default=None, description="3D: the prism's top (m); none: unbounded above"
    )


class WorkspaceSpec(Model):
    """A room: every robot's body stays between ``min`` and ``max`` (its centre R from the walls,
    and H from the floor and the ceiling in 3D)."""

    min: SpacePoint
    max: SpacePoint


class PlannerSpec(Model):
    assignment: Literal["keep", "min_sum", "bottleneck"] | None = None
    method: Literal[
        "auto", "identity", "formation", "straight", "altitude", "lanes", "timing", "scp", "nlp"
    ] = "auto"
    time_limit_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 10.0
    refine: bool = Field(
        default=False,
        description=(
            "after the first certified plan, spend the rest of time_limit_s shortening it: by "
            "SCP warm-started from it, or for method 1's own path by retiming its waypoints"
        ),
    )
    smoothness: Literal["smooth", "linear", "c2"] = Field(
        default="smooth",
        description=(
            "'smooth': every ok plan carries a `trajectory` (piecewise polynomials, C1 at least, "
            "degree <= 7) certified on the curve itself and validated by tracking it; "
            "'c2': the same, with position, velocity and acceleration continuous (no "
            "acceleration jump for a quadrotor's attitude to follow): the curve optimiser's "
            "degree-5 curve, or rest-to-rest at every waypoint, whichever is shorter; "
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
    workspace: WorkspaceSpec | None = Field(
        default=None,
        description=(
            "a box the robots stay in: [x, y] or [x, y, z] corners, as the points; centres keep "
            "R (H on z, in 3D) from its faces"
        ),
    )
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


class Answer(BaseModel):
    """A response model: unknown fields refused, so every field an answer carries is described
    here (tests re-parse real answers against these models)."""

    model_config = ConfigDict(extra="forbid")


class PlanStatus(StrEnum):
    """The status of a plan or batch line (docs/contract.md, "Statuses"); only ``ok`` is safe
    to execute."""

    OK = "ok"
    INFEASIBLE = "infeasible"
    TIME_LIMIT = "time_limit"
    SOLVER_ERROR = "solver_error"
    NOT_CERTIFIED = "not_certified"
    NOT_VALIDATED = "not_validated"
    INVALID = "invalid"
    ERROR = "error"


#: A measured number: JSON has no infinity or NaN, so it is null when not finite (a clearance
#: with no obstacle, an error of a plan of the wrong size, a diverged simulation).
Measured = float | None


def _measured(description: str) -> Any:
    return Field(description=f"{description}; null when not finite")


def _is_none(value: object) -> bool:
    return value is None


def _optional(description: str) -> Any:
    """A field that is left out of the JSON (not written as null) when it does not apply."""
    return Field(default=None, exclude_if=_is_none, description=description)


class CertificateReport(Answer):
    """The exact continuous-time check of a plan (``planner.certificate.certify``) or of a
    trajectory (``planner.smooth.certify_trajectory``), judged against R + margin: ``ok`` only
    when ``violations`` is empty. Distances in m, speeds in m/s, accelerations in m/s^2. For a
    trajectory the speed, acceleration and clearance are sound bounds (docs/model.md
    section 6.4)."""

    ok: bool
    min_separation: Measured = _measured("smallest distance between two robot centres")
    min_clearance: Measured = _measured(
        "smallest distance from a robot centre to an obstacle (null without obstacles)"
    )
    max_speed: Measured = _measured("largest speed")
    max_accel: Measured = _measured("largest acceleration (rest before and after the plan)")
    start_error: Measured = _measured("largest distance of a first position from its start")
    goal_error: Measured = _measured("largest distance of a last position from its goal")
    violations: list[str] = Field(description="what failed, in words; empty when ok")
    radius: float = Field(description="the body's radius R (the request's robot.radius)")
    margin: float = Field(description="the request's robot.margin; R + margin is what is kept")
    min_separation_over_2R: Measured = _measured(
        "min_separation / 2R: above 1, the bodies never touch"
    )
    min_separation_over_2R_margin: Measured = _measured(
        "min_separation / 2(R + margin): what the plan is certified to keep, at least 1 when ok"
    )
    min_clearance_over_R: Measured = _measured("min_clearance / R (null without obstacles)")
    min_clearance_over_R_margin: Measured = _measured(
        "min_clearance / (R + margin) (null without obstacles)"
    )
    linear: CertificateReport | None = _optional(
        "smooth plans: the returned waypoints' own certificate as a linear plan (absent "
        "for a linear plan)"
    )


class IntegratorReport(Answer):
    """The closed-loop integrator's report (``sim.integrator``, docs/model.md section 7):
    ``ok`` only when ``violations`` is empty. Distances in m, speeds in m/s, accelerations in
    m/s^2, times in s."""

    ok: bool
    tracking_error: Measured = _measured("largest distance of a tracked robot from its reference")
    min_separation: Measured = _measured("smallest distance between two tracked robots")
    reference_min_separation: Measured = _measured(
        "smallest distance between two robots on the plan itself"
    )
    min_clearance: Measured = _measured(
        "smallest distance from a tracked robot to an obstacle (null without obstacles)"
    )
    reference_min_clearance: Measured = _measured(
        "smallest distance from the plan to an obstacle (null without obstacles)"
    )
    max_speed: Measured = _measured("largest tracked speed")
    plan_max_speed: Measured = _measured("largest speed of the plan")
    max_accel: Measured = _measured("largest commanded acceleration")
    saturated_fraction: Measured = _measured(
        "fraction of robot-time the command was at the acceleration limit"
    )
    arrived: bool = Field(description="every robot within tolerance of its goal after settling")
    final_goal_error: Measured = _measured("largest distance from a goal after settling")
    goal_error: Measured = _measured("largest distance of the plan's last position from its goal")
    start_error: Measured = _measured(
        "largest distance of the plan's first position from its start"
    )
    dt: float = Field(description="the control period (s)")
    steps: int = Field(description="control intervals simulated")
    settle_time: float = Field(description="time simulated after the plan ends (s)")
    violations: list[str] = Field(description="what failed, in words; empty when ok")
    timed_out: bool = Field(
        default=False, description="the time limit ran out first: the report judges nothing"
    )


class SolverReport(Answer):
    """Which planner produced the plan."""

    method: str = Field(description="the planner (GET /version lists them)")
    iterations: int = 0
    solve_time_s: float = 0.0
    solver_status: str | None = Field(
        default=None, description="the numerical solver's own status, when there is one"
    )
    attempts: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default=[], description="[planner, outcome] of every planner tried, in order"
    )


class PlanMetrics(Answer):
    """Numbers of the plan: the lower bounds once there are goals, the rest once there is a
    plan; a number that does not apply (or is not finite) is left out."""

    makespan_lower_bound: Measured = _optional(
        "no plan for this assignment is shorter (s, docs/model.md section 6)"
    )
    path_length_lower_bound: Measured = _optional(
        "the sum of straight-line distances from starts to goals (m)"
    )
    makespan: Measured = _optional("the plan's duration (s; a smooth plan's curve's)")
    path_length_sum: Measured = _optional("sum of the robots' path lengths along the waypoints (m)")
    min_separation: Measured = _optional("the certificate's smallest separation (m)")
    linear_makespan: Measured = _optional(
        "smooth plans: the duration of the linear plan smoothed (s)"
    )


class SmoothingDetails(Answer):
    """How a smooth plan was made (an ok plan), or what the smooth check found for the linear
    candidate it rejected (a non-ok plan)."""

    pieces: int | None = _optional("ok: pieces of the trajectory")
    degree: int | None = _optional("ok: the trajectory's degree")
    sample_dt: float | None = _optional("ok: the largest step between the sampled waypoints (s)")
    certificate: CertificateReport | None = _optional(
        "rejected: the smoothed trajectory's certificate"
    )
    linear_certificate: CertificateReport | None = _optional(
        "rejected: the sampled waypoints' certificate"
    )
    validation: IntegratorReport | None = _optional(
        "rejected: the integrator's report of tracking the trajectory"
    )


class PlanDetails(Answer):
    """What the target's method chose (method 1, macroscopic; method 2, Möbius) and how a smooth
    plan was made; a field is absent when it does not apply."""

    rotation_deg: float | None = _optional("method 1: the rotation")
    corrective_rotation_deg: float | None = _optional("method 1: the corrective rotation")
    deflation_min_separation: Measured = _optional(
        "method 1: smallest separation through the deflation (m)"
    )
    magnification: float | None = _optional("method 2: the magnification")
    pole_rotation_deg: float | None = _optional("method 2: the rotation that puts the pole mid-gap")
    local_scale: float | None = _optional("method 2: the frame's scale")
    smoothing: SmoothingDetails | None = _optional("smooth requests: see SmoothingDetails")
    tracking_margin: Measured = _optional(
        "linear plans of scp and nlp: the separation beyond 2R (m) the plan keeps for the "
        "tracker's error, the largest bound on how much a near pair's tracked distance may fall "
        "below the plan's (docs/model.md section 7.4); when the bound does not prove the tracked "
        "pairs 2R apart, a warning says why"
    )


PLAN_EXAMPLE: dict[str, Any] = {
    "status": "ok",
    "reason": None,
    "case": 1,
    "goals": [[0.0, 2.0], [1.0, 2.0]],
    "assignment": [0, 1],
    "assignment_method": "min_sum",
    "times": [0.0, 1.25, 2.5],
    "waypoints": [[[0.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [1.0, 1.0]], [[0.0, 2.0], [1.0, 2.0]]],
    "metrics": {
        "makespan_lower_bound": 2.5,
        "path_length_lower_bound": 4.0,
        "makespan": 2.5,
        "path_length_sum": 4.0,
        "min_separation": 1.0,
    },
    "validation": {
        "ok": True,
        "tracking_error": 0.0039,
        "min_separation": 1.0,
        "reference_min_separation": 1.0,
        "min_clearance": None,
        "reference_min_clearance": None,
        "max_speed": 1.0046,
        "plan_max_speed": 1.0,
        "max_accel": 2.0,
        "saturated_fraction": 0.147,
        "arrived": True,
        "final_goal_error": 7.8e-07,
        "goal_error": 0.0,
        "start_error": 0.0,
        "dt": 0.02,
        "steps": 321,
        "settle_time": 2.1,
        "violations": [],
        "timed_out": False,
    },
    "certificate": {
        "ok": True,
        "min_separation": 1.0,
        "min_clearance": None,
        "max_speed": 1.0,
        "max_accel": 2.0,
        "start_error": 0.0,
        "goal_error": 0.0,
        "violations": [],
        "radius": 0.1,
        "margin": 0.0,
        "min_separation_over_2R": 5.0,
        "min_separation_over_2R_margin": 5.0,
        "min_clearance_over_R": None,
        "min_clearance_over_R_margin": None,
    },
    "solver": {
        "method": "straight",
        "iterations": 1,
        "solve_time_s": 0.0004,
        "solver_status": None,
        "attempts": [["straight", "ok"]],
    },
    "details": {},
    "warnings": [],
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
    tau**k`` (and ``z`` from ``coefficients[p][i][2]`` in 3D) for the local time tau in
    [0, durations[p]] (monomial basis, ascending, degree ``degree`` <= 7, so d+1 coefficients
    per axis). Before the first and after the last piece every robot rests. Shape: durations
    (P,), coefficients (P, N, D, d+1), D = 2 or 3 axes."""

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
                        Field(min_length=2, max_length=3),
                    ]
                ],
                Field(min_length=1, max_length=MAX_ROBOTS),
            ]
        ],
        Field(
            min_length=1,
            max_length=TRAJECTORY_MAX_PIECES,
            description=(
                "(P, N, D, d+1): piece, robot, axis (x, y, and z in 3D), ascending coefficient"
            ),
        ),
    ]


class PlanResponse(Answer):
    """A plan (docs/contract.md); ``formation goals`` prints it without ``times`` and
    ``waypoints``."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [PLAN_EXAMPLE]})

    id: str | None = Field(default=None, description="batch lines: the request's id")
    status: PlanStatus
    reason: str | None = Field(default=None, description="why a status is not ok, in words")
    field: str | None = Field(default=None, description="the request field a non-ok status blames")
    case: int | None = Field(
        default=None, description="1 to 4 (docs/model.md section 2), 0 identity"
    )
    goals: list[list[float]] | None = Field(default=None, description="(N, D) m, D = 2 or 3")
    assignment: list[int] | None = Field(
        default=None, description="(N,): the target point robot i took"
    )
    assignment_method: str | None = Field(
        default=None, description="the assignment rule used (keep, min_sum or bottleneck)"
    )
    times: list[float] | None = Field(default=None, description="(K+1,) s")
    waypoints: list[list[list[float]]] | None = Field(
        default=None, description="(K+1, N, D) m, D = 2 or 3 as the request's points"
    )
    trajectory: TrajectorySpec | None = Field(
        default=None,
        description=(
            "smooth plans (planner.smoothness 'smooth', status ok): the curves themselves, from "
            "which `waypoints` are sampled at `times`; `certificate` and `validation` judge them"
        ),
    )
    metrics: PlanMetrics = Field(default_factory=PlanMetrics)
    validation: IntegratorReport | None = Field(
        default=None, description="the integrator's report of tracking the plan (or trajectory)"
    )
    certificate: CertificateReport | None = Field(
        default=None, description="the exact check of the plan (a smooth plan's: its trajectory)"
    )
    solver: SolverReport | None = None
    details: PlanDetails = Field(default_factory=PlanDetails)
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


#: The fields of a plan answer that a plan to check may carry and that are not read.
_NOT_READ = "a field of the plan answer (POST /transform), accepted as it is and not read"


class PlanInput(Model):
    """A plan to check: ``times`` (K+1,) s, ``waypoints`` (K+1, N, D) m, ``goals`` (N, D) m
    (the last waypoint row when absent), and optionally the smooth ``trajectory`` they were
    sampled from: then the trajectory itself is certified and tracked.

    A plan exactly as ``POST /transform`` answered it is accepted: its other fields (``status``,
    ``certificate``, ...) are checked as the answer's and otherwise not read."""

    times: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2)]
    waypoints: Annotated[
        list[Annotated[list[SpacePoint], Field(min_length=2)]], Field(min_length=2)
    ]
    goals: Annotated[list[SpacePoint], Field(min_length=2)] | None = None
    trajectory: TrajectorySpec | None = None
    # The rest of a plan answer (PlanResponse), accepted and not read.
    id: str | None = Field(default=None, description=_NOT_READ)
    status: Annotated[PlanStatus, Field(strict=False)] | None = Field(
        default=None, description=_NOT_READ
    )
    reason: str | None = Field(default=None, description=_NOT_READ)
    field: str | None = Field(default=None, description=_NOT_READ)
    case: int | None = Field(default=None, description=_NOT_READ)
    assignment: list[int] | None = Field(default=None, description=_NOT_READ)
    assignment_method: str | None = Field(default=None, description=_NOT_READ)
    metrics: PlanMetrics | None = Field(default=None, description=_NOT_READ)
    validation: IntegratorReport | None = Field(default=None, description=_NOT_READ)
    certificate: CertificateReport | None = Field(default=None, description=_NOT_READ)
    solver: SolverReport | None = Field(default=None, description=_NOT_READ)
    details: PlanDetails | None = Field(default=None, description=_NOT_READ)
    queue_wait_s: float | None = Field(default=None, description=_NOT_READ)
    warnings: list[str] | None = Field(default=None, description=_NOT_READ)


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


class ValidationResponse(IntegratorReport):
    """The integrator's report of the plan (or of tracking its trajectory) and the exact
    ``certificate`` (a trajectory's, with the waypoints' own as ``certificate.linear``)."""

    certificate: CertificateReport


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
    altitude: Annotated[Positive, Field(le=1e3)] = Field(
        default=1.0, description="crazyswarm: the plan's constant height z (m), > 0"
    )
    takeoff: Annotated[Positive, Field(le=1e3)] | None = Field(
        default=None,
        description=(
            "crazyswarm: start every file with a vertical climb above the robot's start from "
            "this height (m, > 0, below altitude: where the firmware's takeoff leaves it) to "
            "the altitude (3D: to each start's own z, at least robot.height above it); needs "
            "`request`"
        ),
    )
    land: bool = Field(
        default=False,
        description=(
            "crazyswarm: end every file with a vertical descent above the robot's goal (3D: "
            "from its own z) to the take-off height (0.1 m without one); needs `request`"
        ),
    )
    relative: bool = Field(
        default=False,
        description=(
            "crazyswarm: coordinates relative to each robot's first point (for "
            "startTrajectory(relative=True)) instead of absolute (relative=False)"
        ),
    )
    force: bool = Field(
        default=False,
        description="export even a plan that is not ok or does not certify for `request`",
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
    makespan: float = Field(description="the plan's makespan (s)")
    duration: float = Field(
        description="how long every file flies (s): the climb, the plan and the descent"
    )
    refit: bool = Field(description="whether the trajectory was refitted to max_pieces")
    certificate: CertificateReport | None = Field(
        default=None,
        description="the exported trajectory's certificate for `request` (when one is given)",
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
    altitude: Annotated[Positive, Field(le=100)] | None = Field(
        default=None,
        description=(
            "a planar plan's constant flight height (m; null: 1 m); a 3D plan flies its own z "
            "and refuses it"
        ),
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
    """What the flown vehicles did. ``ok``: every pair kept 2R at every step (R the body's
    radius, without the margin; horizontally for a planar plan, in the body's ellipsoid metric
    for a 3D one), every vehicle R from every obstacle (in 3D: a prism's rule, R horizontally or
    H above or below), and every vehicle ended within 5 cm of its goal."""

    ok: bool
    vehicle: str
    radius: float = Field(description="the body's radius R (m)")
    height: float | None = Field(
        default=None, description="a 3D plan's body height H (m, without the margin); null: planar"
    )
    margin: float = Field(description="the margin the plan was made with (m)")
    altitude: float | None = Field(description="a planar plan's flight height (m); null: 3D")
    dt: float = Field(description="the simulation step (s)")
    flown_s: float = Field(description="simulated time: the makespan plus settling (s)")
    makespan: float = Field(description="s")
    max_tracking_error: float = Field(description="m, over every vehicle and step")
    per_robot: list[FlownRobot]
    min_separation: float = Field(
        description="smallest distance of two vehicles (m): horizontal for a planar plan; for a "
        "3D plan in the ellipsoid metric (z times R / H with the body's R and H), comparable to 2R"
    )
    min_separation_over_2R: float
    separation_pair: list[int] = Field(description="the two robots of min_separation")
    separation_time: float = Field(description="when min_separation occurred (s)")
    min_clearance: float | None = Field(description="smallest obstacle clearance (m); null: none")
    recommended_margin: float = Field(
        description="robot.margin (m) to plan with so that these vehicles keep 2R: "
        "1.25 x max_tracking_error + 0.01, rounded up to the millimetre (in 3D 1.25 x the "
        "margin added to R and H that covers max_tracking_error, a little more than it)"
    )
    violations: list[str]
    compute_time_s: float = Field(description="wall time of the flight simulation (s)")
    compute_cpu_s: float = Field(
        description="CPU time of flying the vehicles, summed over the processes (s)"
    )


class HealthResponse(BaseModel):
    status: Literal["ok"] = "ok"
    pool_size: int


class VersionResponse(BaseModel):
    version: str = Field(description="package version of formation-planner")
    contract_version: str = Field(description="version of this contract (openapi/openapi.json)")
    planners: list[str] = Field(description="trajectory planners, in the order 'auto' tries them")


# --- /jobs ---------------------------------------------------------------------------------


class JobState(StrEnum):
    """Where a job is: ``receiving`` (its requests are being stored), ``queued``, ``running``,
    ``done`` (every request has a result line) or ``failed`` (it could not run)."""

    RECEIVING = "receiving"
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class JobCreated(BaseModel):
    """A queued job: poll ``GET /jobs/{id}``."""

    id: str
    status: JobState
    total: int


class JobStatus(BaseModel):
    """Progress of a job: its ``status`` and ``counts`` per result status so far."""

    id: str
    status: JobState
    total: int
    done: int
    counts: dict[PlanStatus, int] = Field(description="finished results per plan status")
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
