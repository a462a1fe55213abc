"""The sweep on a local Ray (tools/ray/sweep.py) against the local sweep, and the Ray Tune search
(tools/ray/tune.py) on a deliberately detuned configuration.

Both drive the real binary: the Ray tasks each run `plumb-sitl sweep --case K`, and the rows
are written by `plumb-sitl sweep --results`. No vehicle instance is used.
"""

import json
import subprocess
import sys
from pathlib import Path

from conftest import BINARY, ROOT

RAY = ROOT / "tools" / "ray"

# 2 scenarios x 2 controllers (a SOGP one and its base, so the SOGP-vs-base column is filled)
# x 2 cable lengths, 3 s each: 8 runs.
SMALL_GRID = """
duration_s = 3.0
[matrix]
scenarios = ["payload-step-x", "payload-step-y"]
controllers = ["pid", "pid-sogp"]
cable_m = [0.5, 1.0]
[limits]
residual_swing_deg_max = 3.0
peak_swing_deg_max = 30.0
all_finite = true
sogp_iae_vs_base_max_pct = 2.0
"""


def _run(cmd, timeout=300):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)


def test_ray_sweep_writes_the_local_sweep_s_rows(tmp_path):
    grid = tmp_path / "small.toml"
    grid.write_text(SMALL_GRID)
    local = _run([BINARY, "sweep", "--grid", grid, "--out", tmp_path / "local", "--jobs", "2"])
    assert local.returncode in (0, 1), local.stderr
    ray = _run([sys.executable, RAY / "sweep.py", "--grid", grid, "--out", tmp_path / "ray",
                "--sitl", BINARY, "--num-cpus", "2"])
    assert ray.returncode == local.returncode, ray.stderr[-3000:]
    assert "8 runs as Ray tasks" in ray.stderr
    for name in ["runs.csv", "runs.jsonl", "summary.txt"]:
        a = (tmp_path / "local" / name).read_text()
        b = (tmp_path / "ray" / name).read_text()
        assert a == b, name
    rows = (tmp_path / "ray" / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 8
    assert rows[0].startswith("case,point,scenario,controller,")
    # The SOGP configuration is compared with its base in both.
    jsonl = [json.loads(x) for x in (tmp_path / "ray" / "runs.jsonl").read_text().splitlines()]
    assert [r["case"]["index"] for r in jsonl] == list(range(8))
    assert all((r["iae_vs_base_pct"] is None) == (r["case"]["controller"] == "pid") for r in jsonl)
    assert ray.stdout == local.stdout


def test_tune_improves_the_score_of_a_detuned_pid(tmp_path):
    # K_P 6 (default 2.4) and K_D 0.5 (default 2.6): under-damped, the payload swings past the
    # grid's 30 deg peak and 3 deg residual limits, and the total IAE is about twice the default
    # gains' (score of the defaults: 1).
    out = tmp_path / "tune"
    cmd = [sys.executable, RAY / "tune.py", "--grid", ROOT / "sitl" / "grids" / "tune-pid.toml",
           "--param", "PLB_PID_P_XY=6", "--param", "PLB_PID_D_XY=0.5",
           "--search", "PLB_PID_P_XY=0.5:6", "--search", "PLB_PID_D_XY=0.5:6",
           "--samples", "6", "--seed", "1", "--num-cpus", "2", "--sitl", BINARY, "--out", out]
    p = _run(cmd, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    report = json.loads(p.stdout.strip().splitlines()[-1])
    print(json.dumps(report, indent=1))
    assert report["trials"] == 6
    start, best = report["start"], report["best"]
    assert start["params"] == {"PLB_PID_P_XY": 6.0, "PLB_PID_D_XY": 0.5}
    assert start["score"] > 2.0, "the detuned gains track worse and fail limits"
    assert best["score"] < 0.5 * start["score"], report
    assert best["score"] < 1.5, "the best trial meets the limits (no +1 penalty)"
    assert json.loads((out / "best.json").read_text()) == report
