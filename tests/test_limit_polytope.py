"""The 3D limit polytope (planner/limit_polytope.py): inside the ball, so a QP's rows never allow
more than the limit, and tight where it points, so a planned direction loses nothing."""

from __future__ import annotations

import numpy as np

from planner.limit_polytope import inscribed_fraction, turned_rows, unit_polytope


def _inside(normals: np.ndarray, offsets: np.ndarray, u: np.ndarray) -> np.ndarray:
    return (u @ normals.T <= offsets + 1e-12).all(axis=-1)


def test_every_point_the_rows_allow_is_within_the_limit_in_any_turn() -> None:
    rng = np.random.default_rng(4)
    directions = rng.normal(size=(20, 3))
    normals, offsets = turned_rows(directions)
    samples = rng.uniform(-1.2, 1.2, size=(20000, 3))
    for m in range(len(directions)):
        kept = samples[_inside(normals[m], offsets, samples)]
        assert len(kept) > 1000  # the rows allow most of the ball
        assert np.linalg.norm(kept, axis=1).max() <= 1.0 + 1e-12


def test_the_expected_direction_keeps_the_whole_limit() -> None:
    rng = np.random.default_rng(5)
    directions = np.vstack([rng.normal(size=(10, 3)), [[0, 0, 1.0], [0, 0, -3.0], [2.0, 0, 0]]])
    normals, offsets = turned_rows(directions)
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    for m, u in enumerate(unit):
        assert _inside(normals[m], offsets, u)
        assert not _inside(normals[m], offsets, 1.001 * u)


def test_it_holds_the_inscribed_ball_and_level_flight_loses_what_the_plane_does() -> None:
    normals, offsets = unit_polytope()
    rng = np.random.default_rng(6)
    u = rng.normal(size=(5000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert _inside(normals, offsets, inscribed_fraction() * u).all()
    # Horizontally it is the planar octagon: every level direction keeps cos(pi / 8).
    a = np.linspace(0, 2 * np.pi, 360)
    level = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    assert _inside(normals, offsets, np.cos(np.pi / 8) * level).all()
    # A climb at a fifth of the limit keeps 97 % of it horizontally along a vertex.
    assert _inside(normals, offsets, np.array([0.97, 0.0, 0.2]))
    # A zero direction keeps the polytope unturned.
    turned, _ = turned_rows(np.zeros((1, 3)))
    assert np.allclose(turned[0], normals)
