#!/usr/bin/env python3
"""Ray Tune search over the gains of one configuration against a sweep grid's score.

    tools/ray/tune.py --grid sitl/grids/tune-pid.toml --param PLB_PID_P_XY=0.6 \\
        --search PLB_PID_P_XY=0.5:6 --search PLB_PID_D_XY=0.5:6 --samples 8 --seed 1

Every trial flies the whole grid with the trial's gains (`plumb-sitl sweep --param ...`, one
core per trial) and is scored on its rows (runs.jsonl):

    score = mean over the grid's runs of [ min(IAE / IAE_ref, 10) + 1 per failed limit ]

IAE is the run's total IAE (x + y + z, m s, against the raw command as the metrics define it),
IAE_ref that of the same case with the core's default gains (one reference sweep before the
search), so the defaults score 1 plus their failures and lower is better; a run that does not
finish, or whose IAE is not finite, counts 10 + 1. The failed limits are the grid's own
([limits]). `--param` sets the configuration's starting point (e.g. a deliberately detuned
gain); the first trial is that point, the others are drawn uniformly from the `--search`
ranges by a seeded generator, so the same command gives the same trials and scores.

Prints one JSON object (start and best score and parameters); writes it to --out/best.json.
Local Ray by default; `--address` or RAY_ADDRESS for a cluster.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

IAE_CAP = 10.0
FAIL_PENALTY = 1.0


def sweep_rows(sitl: str, grid_text: str, params: dict[str, float]) -> list[dict]:
    """The grid's runs.jsonl rows with `params` in every case (a local sweep, one worker)."""
    with tempfile.TemporaryDirectory(prefix="plumb-tune-") as d:
        grid = Path(d) / "grid.toml"
        grid.write_text(grid_text)
        extra = [x for k, v in sorted(params.items()) for x in ("--param", f"{k}={v!r}")]
        common.run([sitl, "sweep", "--grid", str(grid), "--jobs", "1", "--out", d, *extra])
        return [json.loads(line) for line in (Path(d) / "runs.jsonl").read_text().splitlines()]


def total_iae(row: dict) -> float:
    s = row.get("summary")
    if not s:
        return math.nan
    v = [s["axes"][a]["iae_m_s"] for a in "xyz"]
    return math.nan if any(x is None for x in v) else sum(v)


def score(rows: list[dict], ref: list[float]) -> float:
    """The module docstring's score of a grid's rows against the reference IAEs."""
    total = 0.0
    for row, r in zip(rows, ref, strict=True):
        iae = total_iae(row)
        ratio = min(iae / r, IAE_CAP) if math.isfinite(iae) and r > 0 else IAE_CAP
        total += ratio + FAIL_PENALTY * len(row["failures"])
    return total / len(rows)


def parse_kv(text: str, what: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise SystemExit(f"{what} {text!r}: expected NAME=VALUE")
    return name.strip(), value.strip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", required=True, type=Path, help="the grid scored (one configuration)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="the starting configuration: a parameter fixed unless searched (repeatable)")
    ap.add_argument("--search", action="append", default=[], required=True, metavar="NAME=LO:HI",
                    help="a gain to search, uniformly in [LO, HI] (repeatable)")
    ap.add_argument("--samples", type=int, default=8, help="trials, the starting point included")
    ap.add_argument("--seed", type=int, default=0, help="seed of the search")
    ap.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)")
    ap.add_argument("--num-cpus", type=int, help="local Ray only: CPUs to use (default: all)")
    ap.add_argument("--sitl", help="plumb-sitl binary (default: PLUMB_SITL, target/release, PATH)")
    ap.add_argument("--out", type=Path, default=Path("tune-out"), help="output directory")
    a = ap.parse_args(argv)

    sitl = common.binary(a.sitl)
    grid_text = a.grid.read_text()
    start = {k: float(v) for k, v in (parse_kv(p, "--param") for p in a.param)}
    space: dict[str, tuple[float, float]] = {}
    for s in a.search:
        name, rng = parse_kv(s, "--search")
        lo, _, hi = rng.partition(":")
        space[name] = (float(lo), float(hi))
    missing = [k for k in space if k not in start]
    if missing:
        raise SystemExit(f"--search {', '.join(missing)}: give the starting value with --param too")
    # Checked once, here: a bad name or value fails before Ray starts.
    common.list_cases(sitl, a.grid, [f"{k}={v!r}" for k, v in start.items()])

    ref = [total_iae(r) for r in sweep_rows(sitl, grid_text, {})]

    import ray
    from ray import tune
    from ray.tune.search.basic_variant import BasicVariantGenerator

    common.ray_init(a.address, a.num_cpus)

    def trial(config: dict) -> dict:
        params = {**start, **config}
        return {"score": score(sweep_rows(sitl, grid_text, params), ref)}

    a.out.mkdir(parents=True, exist_ok=True)
    tuner = tune.Tuner(
        tune.with_resources(trial, {"cpu": 1}),
        param_space={k: tune.uniform(lo, hi) for k, (lo, hi) in space.items()},
        tune_config=tune.TuneConfig(
            metric="score",
            mode="min",
            num_samples=a.samples,
            search_alg=BasicVariantGenerator(
                points_to_evaluate=[{k: start[k] for k in space}], random_state=a.seed
            ),
        ),
        run_config=tune.RunConfig(storage_path=str(a.out.resolve() / "ray"), name="tune", verbose=0),
    )
    results = tuner.fit()
    trials = []
    for r in results:
        if r.error or "score" not in r.metrics:
            raise SystemExit(f"trial failed: {r.error}")
        trials.append({"params": {**start, **r.config}, "score": r.metrics["score"]})
    ray.shutdown()
    trials.sort(key=lambda t: json.dumps(t["params"], sort_keys=True))
    first = next(t for t in trials if all(t["params"][k] == start[k] for k in space))
    best = min(trials, key=lambda t: (t["score"], json.dumps(t["params"], sort_keys=True)))
    report = {
        "grid": str(a.grid),
        "score": "mean(min(IAE/IAE_ref, 10) + 1 per failed limit)",
        "start": first,
        "best": best,
        "trials": len(trials),
        "seed": a.seed,
    }
    (a.out / "best.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    sys.exit(main())
