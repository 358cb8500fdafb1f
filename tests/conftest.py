"""Shared test set-up: the book's helper scripts (scripts/) importable, and the small
oval with its minimum-curvature raceline for the planner and race tests."""

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))


@pytest.fixture(scope="session")
def oval_mincurv(tmp_path_factory):
    """(track, raceline): the oval of shapes.py and its minimum-curvature line, computed
    once per test session in a fresh cache."""
    from shapes import oval

    from racing_lib.params import av21
    from racing_lib.raceline import optimise

    os.environ["RACING_LIB_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    track = oval()
    return track, optimise(track, av21(), "mincurv")
