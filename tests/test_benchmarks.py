"""The benchmark scripts run: one scenario of the passing batch, end to end, on the club
track's quick minimum-curvature line (the batch itself is chapter 6's, on the road course)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def batch(cache: Path, *args: str) -> str:
    """benchmarks/overtake_batch.py's standard output for one scenario on the club track,
    with the raceline cache in ``cache``."""
    command = [sys.executable, str(ROOT / "benchmarks/overtake_batch.py"),
               "--track", str(ROOT / "examples/tracks/club.csv"), "--method", "mincurv",
               "--count", "1", "--workers", "1", *args]
    env = {**os.environ, "RACING_LIB_CACHE": str(cache)}
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600,
                          check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.slow
def test_the_passing_batch_prints_a_record_per_scenario_and_the_totals(tmp_path):
    (record,) = json.loads(batch(tmp_path, "--json"))
    assert record["seed"] == 0 and record["scenario"] == 0
    assert isinstance(record["passed"], bool)
    for key in ("collisions", "track_limit_violations", "solver_failures"):
        assert isinstance(record[key], int) and record[key] >= 0
    assert record["solve_ms_median"] > 0
    lines = batch(tmp_path, "--horizon", "20").splitlines()
    assert lines[0] == "settings: {'horizon': 20} "
    assert lines[-1].startswith("seed 0: ") and " passed, " in lines[-1]
