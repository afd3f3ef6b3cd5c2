"""The paper's scenes run headless, keep robots apart and out of walls, and write figures."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from sim.fig5 import run_fig5, write_fig5
from sim.particles import ParticleSystem
from sim.plotting import animate_scene, plot_plan, plot_scene
from sim.scenes import (
    SwarmParams,
    circle_to_line,
    line_gap,
    line_to_circle,
    macroscopic_plan,
    min_distance,
    mobius_inverse,
    mobius_plan,
    run_funnel,
    run_macroscopic,
    run_mobius,
    run_tunnel,
)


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


def test_macroscopic_plan_avoids_coincidences_and_scene_is_safe():
    p = SwarmParams(radius=0.05)
    for n in (3, 4, 5, 6, 10, 20):
        phases, info = macroscopic_plan(n, p)
        assert info["line_min_gap"] >= p.need - 1e-9
        assert [ph.name for ph in phases][:2] == ["rotate", "deflate"]
        assert line_gap(n, np.radians(info["offset_deg"])) > 0
    assert macroscopic_plan(20, p)[1]["inflated"]
    result = run_macroscopic(4, max_steps=20000)
    assert result.completed and result.min_separation >= 2 * result.radius
    assert not result.touched_wall


def test_mobius_map_and_exact_inverse():
    alpha = np.linspace(-3.0, 3.0, 13)
    w = circle_to_line(np.exp(1j * alpha))
    assert np.allclose(w.imag, 0.0, atol=1e-12)
    assert np.allclose(w.real, np.tan(alpha / 2))
    assert np.allclose(line_to_circle(w), np.exp(1j * alpha))
    p = SwarmParams(radius=0.05)
    plan = mobius_plan(8, p)
    back = mobius_inverse(plan.goals, np.zeros(2), p.formation_radius, plan.magnification, plan.rho)
    assert np.allclose(back, plan.starts, atol=1e-12)
    assert min_distance(plan.goals) >= p.need - 1e-9
    direction = np.array([np.cos(-plan.rho), np.sin(-plan.rho)])
    off_line = plan.goals - np.outer(plan.goals @ direction, direction)
    assert np.allclose(off_line, 0.0, atol=1e-12)  # every goal on the line at angle -rho


def test_mobius_scene_small_runs():
    result = run_mobius(6, max_steps=30000)
    assert result.completed
    assert result.min_separation >= 2 * result.radius
    assert result.extra["inverse_restores_polygon_error"] < 1e-9


def test_fig5_two_n_values_positive_times(tmp_path):
    result = run_fig5([3, 6])
    assert result.ns == [3, 6]
    assert all(t > 0 for t in result.method1 + result.method2)
    json_path, png_path = write_fig5(result, tmp_path)
    assert json_path.stat().st_size > 0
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
