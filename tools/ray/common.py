"""What the Ray sweep and the Tune search share: the binary, and running it on one case.

The grid's expansion into cases, the runs and the rows all stay in `plumb-sitl` (one
implementation, in Rust): Python only lists the cases (`sweep --list-cases`), has each flown by
the headless binary (`sweep --case K`, one JSON line out) and hands the lines back to the binary
(`sweep --results FILE`), which writes the same runs.csv, runs.jsonl and summary.txt as the
local sweep.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def binary(arg: str | None = None) -> str:
    """The plumb-sitl binary: --sitl, else PLUMB_SITL, else target/release, else PATH."""
    for candidate in (arg, os.environ.get("PLUMB_SITL")):
        if candidate:
            return str(Path(candidate).resolve())
    built = ROOT / "target" / "release" / "plumb-sitl"
    if built.exists():
        return str(built)
    found = shutil.which("plumb-sitl")
    if not found:
        raise SystemExit("plumb-sitl not found: build it (cargo build --release -p plumb-sitl) or pass --sitl")
    return found


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    """Run `cmd`, raising with its stderr if it fails with an error (exit code 2)."""
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()}")
    return p


def list_cases(sitl: str, grid: Path, params: list[str]) -> list[dict]:
    extra = [a for p in params for a in ("--param", p)]
    out = run([sitl, "sweep", "--grid", str(grid), "--list-cases", *extra]).stdout
    return json.loads(out)


def fly_case(sitl: str, grid_text: str, index: int, params: list[str]) -> str:
    """Fly case `index` of the grid (given as text, so a cluster worker needs only the binary)
    and return its JSON result line."""
    extra = [a for p in params for a in ("--param", p)]
    with tempfile.TemporaryDirectory(prefix="plumb-ray-") as d:
        grid = Path(d) / "grid.toml"
        grid.write_text(grid_text)
        out = run([sitl, "sweep", "--grid", str(grid), "--case", str(index), *extra]).stdout
    line = out.strip()
    json.loads(line)  # one JSON line, or fail here
    return line


def ray_init(address: str | None, num_cpus: int | None = None) -> None:
    """Local Ray unless --address or RAY_ADDRESS names a cluster."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS")
    kw = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(num_cpus=num_cpus, **kw)
