"""The paper's scenes run headless, drive the product's own methods, keep robots apart and out of
walls, and write figures."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from planner.formation import Formation
from planner.macroscopic import macroscopic_transform
from planner.mobius import mobius_goals
from planner.validation import closest_pair
from sim.fig5 import run_fig5, write_fig5
from sim.particles import ParticleSystem
from sim.plotting import animate_scene, plot_plan, plot_scene
from sim.scenes import SCENES, SwarmParams, run_scene
from sim.scenes.driven import deflation_floor, run_funnel, run_tunnel
from sim.scenes.macroscopic import macroscopic_to_line, run_macroscopic
from sim.scenes.mobius import mobius_to_line, run_mobius


def test_spring_pulls_free_particle_to_fixed_one():
    for integrator in ("euler", "rk4"):
        ps = ParticleSystem(drag=0.5, integrator=integrator)
        anchor = ps.make_particles(np.array([[0.0, 0.0]]), fixed=True)
        ball = ps.make_particles(np.array([[1.0, 0.0]]))
        ps.make_springs(anchor, ball, strength=10.0, damping=2.0, rest=0.2)
        for _ in range(2000):
            ps.step(0.01)
        assert np.allclose(ps.x[anchor], 0.0)
        assert np.linalg.norm(ps.x[ball]) == pytest.approx(0.2, abs=1e-3)
        assert ps.age[ball][0] == pytest.approx(20.0)


def test_repulsion_pushes_apart():
    ps = ParticleSystem()
    a = ps.make_particles(np.array([[0.0, 0.0], [0.1, 0.0]]))
    ps.make_attractions(a[:1], a[1:], strength=-1.0, min_distance=0.05)
    for _ in range(100):
        ps.step(0.01)
    assert ps.x[1, 0] - ps.x[0, 0] > 0.1


@pytest.mark.parametrize("n", [5, 6])
def test_tunnel_gets_every_robot_through_without_touching(n):
    result = run_tunnel(n, max_steps=5000)
    assert result.completed
    assert not result.touched_wall and not result.passed_through_wall
    assert result.min_wall_clearance > 0
    assert result.min_separation >= 2 * result.radius
    assert np.all(result.positions[-1, :, 0] > 6.0)  # every robot beyond the tunnel's end
    assert {"deflating", "inflating"} <= set(result.state)
    assert result.s_y.min() < 0.5 < result.s_y[-1]


def test_funnel_deflates_partially_and_clears_walls():
    result = run_funnel(5, max_steps=6000)
    assert result.completed and not result.touched_wall
    assert result.min_separation >= 2 * result.radius
    assert result.extra["e"] != 1.0


def test_deflation_floor_is_what_method_1_certifies():
    p = SwarmParams()
    for n, e in ((5, 1.0), (6, 1.0), (5, 1.25)):
        formation = Formation(n, p.formation_radius, elongation=e)
        floor = deflation_floor(formation, p.planning_radius)
        s_x, s_y = formation.shaping_radii
        assert 0.0 <= floor < s_y
        angles = formation.angles()
        pts = np.column_stack([s_x * np.cos(angles), floor * np.sin(angles)])
        assert closest_pair(pts)[0] >= p.need * (1 - 1e-9)


def test_method_1_leg_is_the_products_own_plan():
    p = SwarmParams(radius=0.05)
    for n in (3, 4, 5, 6, 10, 20):
        leg, result = macroscopic_to_line(n, p)
        own = macroscopic_transform(
            Formation(n, p.formation_radius), ("auto", 0.0), robot_radius=p.planning_radius
        )
        assert np.allclose(leg.plan.positions[-1], own.goals, atol=1e-9)
        assert leg.planner == "formation"
        assert result.result.certificate.ok
        assert leg.makespan == pytest.approx(result.metrics["makespan"])
        assert leg.details["line_min_gap"] >= p.need * (1 - 1e-9)
        assert np.allclose(leg.plan.positions[-1][:, 1], 0.0, atol=1e-12)  # a line along x
    assert macroscopic_to_line(20, p)[0].details["inflated"]
    assert not macroscopic_to_line(6, p)[0].details["inflated"]


def test_macroscopic_scene_is_safe():
    result = run_macroscopic(4)
    assert result.completed and result.min_separation >= 2 * result.radius
    assert not result.touched_wall and not result.passed_through_wall
    legs = result.extra["legs"]
    assert [leg["name"] for leg in legs] == ["polygon_to_line", "translate", "line_to_polygon"]
    assert legs[0]["planner"] == legs[2]["planner"] == "formation"
    # Back on the polygon it started from, moved past the tunnel.
    start = Formation(4, 1.0).positions()
    shift = result.positions[-1].mean(axis=0) - start.mean(axis=0)
    assert np.abs(result.positions[-1] - (start + shift)).max() <= 0.2 * result.radius + 1e-9
    assert result.time_taken >= result.extra["script_time"]


def test_method_2_leg_is_the_products_own_plan_and_inverts_exactly():
    p = SwarmParams(radius=0.05)
    leg, result = mobius_to_line(8, p)
    start = Formation(8, p.formation_radius).positions()
    own = mobius_goals(start, "circle_to_line", robot_radius=p.planning_radius)
    assert np.allclose(leg.plan.positions[-1], own.goals, atol=1e-12)
    assert np.allclose(own.invert(own.goals), start, atol=1e-12)
    assert result.result.certificate.ok
    assert leg.details["magnification"] == pytest.approx(own.magnification)
    assert leg.details["line_min_gap"] >= p.need * (1 - 1e-9)
    assert np.allclose(own.goals[:, 1], 0.0, atol=1e-12)  # the line lies along x


def test_mobius_scene_small_runs():
    result = run_mobius(6)
    assert result.completed
    assert result.min_separation >= 2 * result.radius
    assert not result.touched_wall and not result.passed_through_wall
    assert result.extra["inverse_restores_polygon_error"] < 1e-9
    assert [leg["name"] for leg in result.extra["legs"]] == [
        "circle_to_line",
        "translate",
        "line_to_circle",
    ]


def test_registry_runs_by_name_and_matches_the_cli():
    from api.cli.sim import SCENES as CLI_SCENES

    assert tuple(CLI_SCENES) == SCENES
    with pytest.raises(ValueError, match="unknown scene"):
        run_scene("maze", 5)
    steps: list[int] = []
    result = run_scene("tunnel", 5, max_steps=250, progress=steps.append)
    assert not result.completed and len(result.times) == 250
    assert sum(steps) == 200  # reported every 100 steps


def test_fig5_reports_plan_makespan_and_simulated_time(tmp_path):
    labels: list[str] = []
    result = run_fig5([3, 6], progress=labels.append)
    assert result.ns == [3, 6]
    assert labels == ["n=3 method 1", "n=3 method 2", "n=6 method 1", "n=6 method 2"]
    for method in (1, 2):
        for plan, sim in zip(result.makespans(method), result.sim_times(method), strict=True):
            assert 0 < plan <= sim  # the robots settle only after the plan has ended
    assert [r.method1.planner for r in result.rows] == ["formation", "formation"]
    json_path, png_path = write_fig5(result, tmp_path)
    data = json.loads(json_path.read_text())
    assert data["method1_plan_makespan"] == result.makespans(1)
    assert data["method2_sim_time"] == result.sim_times(2)
    with Image.open(png_path) as im:
        assert im.size[0] > 100
    assert "avg" in result.table()


def test_pngs_and_gif_are_written(tmp_path):
    result = run_tunnel(5, max_steps=800)  # a short, incomplete run is enough to draw
    png = plot_scene(result, tmp_path / "paths.png")
    gif = animate_scene(result, tmp_path / "run.gif", frames=10, dpi=50)
    for path in (png, gif):
        assert path.stat().st_size > 0
        with Image.open(path) as im:
            assert im.size[0] > 50
    from planner.problem import Plan, Problem, RobotLimits

    starts = np.array([[0.0, 0.0], [1.0, 0.0]])
    problem = Problem.build(starts, starts + [0, 2.0], RobotLimits(0.1, 1.0, 2.0))
    plan = Plan(np.array([0.0, 2.0]), np.stack([starts, starts + [0, 2.0]]))
    with Image.open(plot_plan(problem, plan, tmp_path / "plan.png")) as im:
        assert im.size[0] > 50
