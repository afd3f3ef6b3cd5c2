"""Planar requests give the answers they gave before the 3D work (tests/planar_answers.py)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from tests.planar_answers import FILE, answer, cases

RECORDED: dict[str, dict[str, Any]] = json.loads(FILE.read_text())["answers"]


@pytest.mark.parametrize("key", sorted(RECORDED))
def test_a_planar_answer_is_as_recorded(key: str) -> None:
    name, smoothness = key.split("/")
    got, want = answer(cases()[name], smoothness), RECORDED[key]
    assert (got["status"], got["method"]) == (want["status"], want["method"]), key
    assert np.allclose(got["goals"], want["goals"], rtol=0, atol=1e-9)
    if want["linear_makespan"] is None:  # a linear answer: its waypoints are the plan
        assert got["linear_makespan"] is None
    else:
        assert got["linear_makespan"] == pytest.approx(want["linear_makespan"], rel=1e-9)
    if smoothness == "linear" and want["waypoints"] is not None:
        # Round-off of another machine's BLAS may move a waypoint by far less than a micrometre.
        assert np.allclose(got["times"], want["times"], rtol=0, atol=1e-9)
        assert np.allclose(got["waypoints"], want["waypoints"], rtol=0, atol=1e-6)


def test_the_recording_covers_every_planner_auto_reaches_in_the_plane() -> None:
    methods = {want["method"] for want in RECORDED.values()}
    assert {"formation", "lanes", "scp"} <= methods, methods
