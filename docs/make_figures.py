"""Regenerate the README's figure from a real plan: ``python docs/make_figures.py``.

Plans the contract's polygon-to-line Möbius request (``api.contract.schemas.REQUEST_EXAMPLE``)
through the same pipeline as ``POST /transform`` and draws it with ``sim.plotting.plot_plan`` to
docs/plan.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from api.contract.convert import parse_request, problem_from_request  # noqa: E402
from api.contract.schemas import REQUEST_EXAMPLE  # noqa: E402
from api.pipeline.run import plan as plan_request  # noqa: E402
from planner.problem import Plan  # noqa: E402
from sim.plotting import plot_plan  # noqa: E402


def main() -> int:
    request = parse_request(REQUEST_EXAMPLE)
    out = plan_request(request)
    if out.status != "ok":
        print(f"the example did not plan: {out.status}: {out.reason}", file=sys.stderr)
        return 1
    problem = problem_from_request(request)
    plan = Plan(np.asarray(out.times), np.asarray(out.waypoints))
    title = (
        f"hexagon to line (Möbius, exact), n = {problem.n}, R = {problem.robot.radius:g} m, "
        f"makespan {plan.makespan:.2f} s"
    )
    path = plot_plan(problem, plan, ROOT / "docs" / "plan.png", title=title)
    method = out.solver.method if out.solver else "?"
    print(f"wrote {path.relative_to(ROOT)} ({method}, {out.status})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
