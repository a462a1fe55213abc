#!/usr/bin/env python3
"""`plumb-sitl sweep` on a Ray cluster: each case of the grid a Ray task running the headless
binary; the same runs.csv, runs.jsonl and summary.txt as the local sweep, row for row.

    tools/ray/sweep.py --grid sitl/grids/nominal.toml --out target/sweep-nominal-ray
    tools/ray/sweep.py --grid sitl/grids/ranges.toml --address ray://head:10001

Local Ray by default; `--address` or RAY_ADDRESS for a cluster. On a cluster every node needs
the same plumb-sitl binary at the path given by --sitl (or PLUMB_SITL); the grid travels with
the task. Exit code as the local sweep's: 0 all runs pass, 1 some fail, 2 an error.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", required=True, type=Path, help="the grid file (sitl/grids/)")
    ap.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)")
    ap.add_argument("--out", type=Path, help="output directory (default: sweep-<grid name>)")
    ap.add_argument("--sitl", help="plumb-sitl binary (default: PLUMB_SITL, target/release, PATH)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="override a core parameter in every case (repeatable)")
    ap.add_argument("--num-cpus", type=int, help="local Ray only: CPUs to use (default: all)")
    a = ap.parse_args(argv)

    sitl = common.binary(a.sitl)
    out = a.out or Path(f"sweep-{a.grid.stem}")
    grid_text = a.grid.read_text()
    cases = common.list_cases(sitl, a.grid, a.param)

    import ray

    common.ray_init(a.address, a.num_cpus)
    fly = ray.remote(num_cpus=1)(common.fly_case)
    pending = [fly.remote(sitl, grid_text, c["index"], a.param) for c in cases]
    print(f"ray sweep {a.grid}: {len(cases)} runs as Ray tasks on {int(ray.cluster_resources().get('CPU', 0))} CPUs",
          file=sys.stderr)
    lines = ray.get(pending)
    ray.shutdown()

    out.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", suffix=".jsonl", dir=out, delete=False) as f:
        f.write("".join(line + "\n" for line in lines))
        results = Path(f.name)
    try:
        extra = [x for p in a.param for x in ("--param", p)]
        p = common.run([sitl, "sweep", "--grid", str(a.grid), "--results", str(results), "--out", str(out), *extra])
    finally:
        results.unlink()
    sys.stdout.write(p.stdout)
    return p.returncode


if __name__ == "__main__":
    sys.exit(main())
