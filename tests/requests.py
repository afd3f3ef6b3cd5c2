"""Named requests shared by the CLI, service and batch tests (docs/contract.md shapes)."""

from __future__ import annotations

from typing import Any

ROBOT = {"radius": 0.1, "max_speed": 1.0, "max_accel": 2.0}


def polygon(n: int = 6, radius: float = 1.0, **kw: Any) -> dict[str, Any]:
    return {"polygon": {"n": n, "radius": radius, **kw}}


def request(start: dict[str, Any], target: dict[str, Any], **planner: Any) -> dict[str, Any]:
    return {"start": start, "target": target, "robot": dict(ROBOT), "planner": planner}


POLYGON_TO_LINE = request(polygon(6), {"mobius": {"map": "circle_to_line"}})
MACRO_DEFLATE = request(polygon(6), {"macroscopic": {"shaping_radii": [1.5, 0.0]}})
ROTATE_CENTROID = request(polygon(5), {"elementary": {"rotate_deg": 30.0}})
ROTATE_PIVOT = request(polygon(5), {"elementary": {"rotate_deg": 30.0, "about": 2}})
EXPLICIT = request(
    {"points": [[0.0, 0.0], [1.0, 0.0]]}, {"points": [[1.0, 2.0], [0.0, 2.0]]}, assignment="min_sum"
)
POLYGON_TARGET = request(polygon(4, 1.0), {"polygon": {"n": 4, "radius": 2.0, "centroid": [5, 0]}})

#: (request, field the error must name)
INVALID: list[tuple[dict[str, Any], str]] = [
    (request({"points": [[0, 0]]}, {"points": [[1, 1]]}), "start.points"),
    (request({"points": [[0, 0], [1]]}, {"points": [[1, 1], [2, 2]]}), "start.points[1]"),
    (request(polygon(1), {"mobius": {}}), "start.polygon.n"),
    (request(polygon(100_000), {"mobius": {}}), "start.polygon.n"),
    (request(polygon(6, -1.0), {"mobius": {}}), "start.polygon.radius"),
    (request(polygon(6, elongation=0.0), {"mobius": {}}), "start.polygon.elongation"),
    (request({"points": [[0, 0], [0.1, 0]]}, {"points": [[5, 5], [9, 9]]}), "start"),
    (request({"points": [[0, 0], [1, 0]]}, {"points": [[5, 5], [5.05, 5]]}), "target"),
    (
        request(
            polygon(6),
            {
                "mobius": {
                    "map": "custom",
                    "coefficients": {"a": [1, 0], "b": [2, 0], "c": [1, 0], "d": [2, 0]},
                }
            },
        ),
        "target.mobius.coefficients",
    ),
    (
        request(
            polygon(2),
            {
                "mobius": {
                    "map": "custom",
                    "coefficients": {"a": [1, 0], "b": [0, 0], "c": [1, 0], "d": [1, 0]},
                }
            },
        ),
        "start[1]",
    ),
    (request(polygon(6), {"mobius": {"map": "custom"}}), "target.mobius.coefficients"),
    (request(polygon(6), {"mobius": {"map": "sideways"}}), "target.mobius.map"),
    (request(polygon(6), {"warp": {}}), "target"),
    (
        request(polygon(6), {"macroscopic": {"shaping_radii": [0, 0]}}),
        "target.macroscopic.shaping_radii",
    ),
    (request({"points": [[0, 0], [1, 0]]}, {"macroscopic": {"shaping_radii": [1, 0]}}), "start"),
    (
        request(polygon(5), {"elementary": {"rotate_deg": 10, "about": 9}}),
        "target.elementary.about",
    ),
    ({**POLYGON_TO_LINE, "robot": {"radius": 0.0}}, "robot.radius"),
    ({**POLYGON_TO_LINE, "colour": "red"}, "colour"),
    ({**POLYGON_TO_LINE, "planner": {"method": "teleport"}}, "planner.method"),
    ({**POLYGON_TO_LINE, "obstacles": [{"polygon": [[0, 0], [1, 0]]}]}, "obstacles[0].polygon"),
]
