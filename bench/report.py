#!/usr/bin/env python3
"""Collects the raw outputs of bench/run.sh into bench/results/ (JSON + Markdown).

Subcommands (all called by bench/run.sh):
  machine                         JSON facts of this machine and toolchain, on stdout
  profile ELF JSONL               the M4 PC-sampling profile mapped to functions, on stdout
  symbols ELF                     bytes of code and data of an image by crate, on stdout
  check RAW BASELINE MARGIN_PCT   the regression check of tests/run.sh (exit 1 on a regression)
  baseline RAW BASELINE           write BASELINE from RAW (callgrind counts)
  gate JSONL LIMIT TICK_LIMIT     exit 1 if a configuration's worst step in one M4 image's output
                                  exceeds LIMIT instructions, or its worst whole tick TICK_LIMIT
                                  (tests/run.sh, via bench/run.sh --gate)
  assemble RAW_DIR RESULTS_DIR README FULL [STEPS [CRITERION_FILTER]]
                                  results.json, results.md, the README section; prints the table.
                                  STEPS (default 2,3,4,5, and 1 if FULL is 1): the steps of
                                  bench/run.sh that ran; the figures of the others are kept from
                                  the previous results.json. CRITERION_FILTER (a regex): step 1 ran
                                  only the criterion cases matching it; their medians replace the
                                  previous ones and every other median is kept
"""

import bisect
import collections
import datetime
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys

CONTROLLERS = ["pid", "pid-sogp", "ibs", "ibs-sogp", "ibks", "ibks-sogp"]
BUDGETS = [16, 32, 50, 100]
PERIOD_S = 0.01  # 100 Hz: the flight core's period (firmware/src/timing.rs)
M4_HZ = 168e6
M4_BUDGET = int(M4_HZ * PERIOD_S)  # instructions in one period at one instruction per cycle
TARGET_STEP_SOGP = 84_000  # 5 % of M4_BUDGET: the mean of a SOGP step
TARGET_STEP_SOGP_WORST = 126_000  # 7.5 % of M4_BUDGET: the worst SOGP step (gated by tests/run.sh)
TARGET_CASCADE = 12_000
TARGET_TICK_WORST = 200_000  # the whole autopilot tick, worst (gated by tests/run.sh)
TARGET_CORE_BYTES = 64 * 1024  # FlightCore<50>
TARGET_FLASH_BYTES = 128 * 1024  # the M4 image
TARGET_WORST_OVER_MEAN = 1.5
TARGET_GROWTH = (3.5, 4.5)  # per doubling of N
TARGET_RTF = 1000.0
# Serve mode (issue item 5): at real time, 0 missed deadlines and p99 lateness under 1 ms over
# 10 minutes.
TARGET_SERVE_P99_US = 1000
TARGET_SERVE_MISSED = 0
TARGET_SERVE_S = 600.0
SERVE_RUNS = [("serve.json", 1.0), ("serve-speed10.json", 10.0)]
# plumb-sitl's pacer keeps the lateness of at most this many ticks (sitl/src/pacer.rs).
SERVE_MAX_SAMPLES = 60_000
# The MAVLink cases of mavlink/benches/icount.rs and mavlink.rs: what one call does.
MAVLINK_CASES = {
    "mavlink_encode_telemetry": "encode: `Autopilot::transmit` when every default stream is due, both links",
    "mavlink_decode_telemetry": "decode: `FrameReader` + `Frame::decode` of every frame of that set",
    "mavlink_decode_telemetry_resync": "decode of the same bytes after 100 bytes of garbage (noise with a start marker every 10 bytes)",
}
README_BEGIN = "<!-- loop-timing:begin (bench/run.sh writes this section) -->"
README_END = "<!-- loop-timing:end -->"


def sogp_points(m4, key):
    """(N, the SOGP's `key`) for the budgets from 32 up that have it: the points fit_n2_n fits."""
    return [(n, m4[f"m4-n{n}"]["sogp"][key]) for n in BUDGETS
            if n >= 32 and m4.get(f"m4-n{n}", {}).get("sogp", {}).get(key)]


def fit_n2_n(pts):
    """Least-squares fit of cost = a N² + b N to the (N, cost) points: (a, b, the O(N) part's share at N = 50)."""
    s11 = sum(n ** 4 for n, _ in pts)
    s12 = sum(n ** 3 for n, _ in pts)
    s22 = sum(n ** 2 for n, _ in pts)
    t1 = sum(n ** 2 * v for n, v in pts)
    t2 = sum(n * v for n, v in pts)
    det = s11 * s22 - s12 * s12
    a = (t1 * s22 - t2 * s12) / det
    b = (s11 * t2 - s12 * t1) / det
    return a, b, b * 50 / (a * 2500 + b * 50)


def run(cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return ""


def jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip().startswith("{")]


def fmt(n):
    return f"{int(round(n)):,}"


def pct(n, of):
    return f"{100.0 * n / of:.1f} %"


# ---------------------------------------------------------------------------------------------
def machine():
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    commit = run(["git", "rev-parse", "--short", "HEAD"])
    dirty = run(["git", "status", "--porcelain", "--untracked-files=no"])
    print(json.dumps({
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "commit": commit + ("+changes" if dirty else ""),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "rustc": run(["rustc", "-V"]),
        "qemu": run(["qemu-system-arm", "--version"]).splitlines()[0] if run(["qemu-system-arm", "--version"]) else "",
        "valgrind": run(["valgrind", "--version"]),
        "load_average_1_5_15": list(os.getloadavg()),
    }, indent=1))


# ---------------------------------------------------------------------------------------------
def elf_symbols(elf):
    """(address, size, demangled name, type) of the image's functions and objects."""
    out = run(["readelf", "-sW", "-C", elf])
    syms = []
    for line in out.splitlines():
        p = line.split(None, 7)
        if len(p) >= 8 and p[3] in ("FUNC", "OBJECT") and p[1] != "00000000":
            try:
                syms.append((int(p[1], 16) & ~1, int(p[2]), p[7], p[3]))
            except ValueError:
                continue
    syms.sort()
    return syms


def is_softfloat(name):
    return (name.startswith("compiler_builtins::float") or name.startswith("__aeabi_d")
            or name.startswith("__aeabi_f2d") or name in ("fmin", "fmax", "fminf", "fmaxf")
            or name.startswith("compiler_builtins::math"))


def is_f64_softfloat(name):
    return is_softfloat(name) and name not in ("fminf", "fmaxf")


def short(name):
    name = re.sub(r"<(_,)*_>", "", name)
    for prefix in ("plumb_firmware::", "compiler_builtins::float::", "libm::math::", "plumb_bench_m4::"):
        name = name.replace(prefix, "")
    return name


def profile(elf, path):
    funcs = [s for s in elf_symbols(elf) if s[3] == "FUNC"]
    starts = [s[0] for s in funcs]

    def fn(a):
        i = bisect.bisect_right(starts, a) - 1
        if i >= 0 and a < funcs[i][0] + max(funcs[i][1], 2):
            return funcs[i][2]
        return "(outside .text)" if a == 0 else "?"

    res, cur = {}, None
    for d in jsonl(path):
        if d["kind"] == "profile":
            cur = {"samples": d["samples"], "lost": d["lost"], "self": collections.Counter(),
                   "f64_callers": collections.Counter()}
            res[d["controller"]] = cur
        elif d["kind"] == "pair" and cur is not None:
            f = fn(d["pc"])
            cur["self"][f] += d["n"]
            if is_f64_softfloat(f):
                caller = fn(d["lr"])
                cur["f64_callers"][caller if not is_softfloat(caller) else f + " (nested)"] += d["n"]
    out = {}
    for c, r in res.items():
        tot = sum(r["self"].values()) or 1
        soft = sum(v for k, v in r["self"].items() if is_f64_softfloat(k))
        minmax = sum(v for k, v in r["self"].items() if k in ("fminf", "fmaxf"))
        out[c] = {
            "samples": r["samples"],
            "lost": r["lost"],
            "f64_softfloat_share": soft / tot,
            "f32_minmax_libcall_share": minmax / tot,
            "self": [[short(k), v / tot] for k, v in r["self"].most_common(12)],
            "f64_by_caller": [[short(k), v / tot] for k, v in r["f64_callers"].most_common(8)],
        }
    print(json.dumps(out, indent=1))


def symbols(elf):
    by = collections.Counter()
    for addr, size, name, _ in elf_symbols(elf):
        n = name.lstrip("<")
        if n.startswith("__aeabi") or n.startswith("compiler_builtins") or n in ("fmin", "fmax", "fminf", "fmaxf"):
            crate = "soft float (compiler_builtins)"
        elif n.startswith("plumb_firmware"):
            crate = "plumb_firmware"
        elif n.startswith("plumb_mavlink"):
            crate = "plumb_mavlink"
        elif n.startswith("mavlink") or n.startswith("_$LT$mavlink") or "mavlink..dialects" in n:
            crate = "mavlink (common dialect)"
        elif n.startswith("nalgebra"):
            crate = "nalgebra"
        elif n.startswith("libm"):
            crate = "libm"
        elif n.startswith("plumb_bench_m4"):
            crate = "benchmark harness + canned model"
        elif n.startswith("core::") or n.startswith("&") or n.startswith("cortex_m"):
            crate = "core::fmt, cortex-m, semihosting"
        else:
            crate = "other"
        if addr < 0x2000_0000:
            by[crate] += size
    print(json.dumps(dict(by.most_common()), indent=1))


# ---------------------------------------------------------------------------------------------
def per_call(raw):
    return {d["case"]: d["ir"] / d["calls"] for d in jsonl(raw)}


def work_per_call(raw):
    """What one call of a case processes, where the case says (the MAVLink cases: bytes, frames)."""
    return {d["case"]: {k: v for k, v in d.items() if k not in ("case", "calls", "ir")}
            for d in jsonl(raw) if set(d) - {"case", "calls", "ir"}}


def baseline(raw, path):
    cur = per_call(raw)
    data = {
        "what": "callgrind instructions (Ir) per call of each case of firmware/benches/icount.rs and mavlink/benches/icount.rs, "
                "bench profile; tests/run.sh fails when a case grows past its figure by more than "
                "margin_pct. Regenerate with bench/run.sh --update-baseline after a deliberate change.",
        "margin_pct": 10,
        "rustc": run(["rustc", "-V"]),
        "cases": {k: round(v) for k, v in cur.items()},
    }
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")
    print(f"wrote {path} ({len(cur)} cases)")


def check(raw, path, margin_pct):
    margin = float(margin_pct)
    with open(path) as f:
        base = json.load(f)
    cur = {k: round(v) for k, v in per_call(raw).items()}
    failed = []
    print(f"{'case':<28} {'baseline Ir':>14} {'now Ir':>14} {'change':>8}")
    for case, b in base["cases"].items():
        now = cur.get(case)
        if now is None:
            print(f"{case:<28} {fmt(b):>14} {'missing':>14}")
            failed.append(case)
            continue
        ch = 100.0 * (now - b) / b
        flag = " REGRESSION" if ch > margin else (" (cheaper: consider --update-baseline)" if ch < -margin else "")
        print(f"{case:<28} {fmt(b):>14} {fmt(now):>14} {ch:+7.1f}%{flag}")
        if ch > margin:
            failed.append(case)
    for case in sorted(set(cur) - set(base["cases"])):
        print(f"{case:<28} {'(new)':>14} {fmt(cur[case]):>14}")
    if base.get("rustc") and base["rustc"] != run(["rustc", "-V"]):
        print(f"note: the baseline was taken with {base['rustc']}; counts move a little with the compiler")
    if failed:
        print(f"instruction counts grew by more than {margin:g} % over {path}: {', '.join(failed)}")
        print("If the growth is deliberate, rerun `bench/run.sh --update-baseline` and commit the baseline.")
        sys.exit(1)
    print(f"instruction counts within +{margin:g} % of the baseline ({len(base['cases'])} cases)")


# ---------------------------------------------------------------------------------------------
def load_m4(raw_dir):
    m = {}
    for cpu in ("m4", "m7"):
        for n in BUDGETS:
            p = os.path.join(raw_dir, "m4", f"{cpu}-n{n}.jsonl")
            if not os.path.exists(p):
                continue
            rec = {"steps": {}, "tick": {}, "flops": {}}
            for d in jsonl(p):
                k = d["kind"]
                if k == "meta":
                    rec["meta"] = d
                elif k == "step":
                    rec["steps"][d["controller"]] = d
                elif k == "tick":
                    rec["tick"][d["controller"]] = d
                elif k == "sogp":
                    rec["sogp"] = d
                elif k in ("signing", "sqrt_check"):
                    rec[k] = d
                elif k == "flop":
                    rec["flops"][d["op"]] = d["insns_x10"] / 10.0
                elif k == "fence":
                    rec["fence"] = d
                elif k == "size":
                    sz = dict(d)
                    sz["flash"] = d["vector_table"] + d["text"] + d["rodata"] + d["data"]
                    sz["ram_static"] = d["data"] + d["bss"] + d["uninit"]
                    sz["ram_static_core"] = sz["ram_static"] - d["bench_statics_bytes"]
                    # What a board holds: the autopilot (endpoint, navigator, core) and the tick's stack.
                    ticks = rec["tick"].values()
                    if ticks and "autopilot_bytes" in d:
                        sz["tick_stack_bytes"] = max(t["stack_bytes"] for t in ticks)
                        sz["board_ram"] = d["autopilot_bytes"] + sz["tick_stack_bytes"]
                    rec["size"] = sz
                elif k == "size_micro":
                    # The micro image (bench/m4 --features micro): the measurements outside a flight.
                    sz = dict(d)
                    sz["flash"] = d["vector_table"] + d["text"] + d["rodata"] + d["data"]
                    rec["size_micro"] = sz
            m[f"{cpu}-n{n}"] = rec
    return m


def criterion_medians(root="target/criterion", pattern=""):
    """Medians of the cases under root; only those matching the regex pattern, if one is given."""
    out = {}
    for dirpath, _, files in os.walk(root):
        if dirpath.endswith(os.sep + "new") and "estimates.json" in files:
            with open(os.path.join(dirpath, "estimates.json")) as f:
                est = json.load(f)
            case = os.path.relpath(os.path.dirname(dirpath), root).replace(os.sep, "/")
            if pattern and not re.search(pattern, case):
                continue
            out[case] = {"median_ns": est["median"]["point_estimate"],
                         "ci95_ns": [est["median"]["confidence_interval"]["lower_bound"],
                                     est["median"]["confidence_interval"]["upper_bound"]]}
    return dict(sorted(out.items()))


def whole_update_growth(m4, gr):
    """The growth per doubling of N of the SOGP's whole update, said in words: what it measures, the
    factors against the issue's 3.5-4.5, and the fit that says why."""
    g = {(x["from"], x["to"]): x["per_doubling"] for x in gr if x["kind"] == "update_worst"}
    if not g:
        return ""
    lo, hi = TARGET_GROWTH
    pairs = "; ".join(f"{a}→{b} × {v:.2f}" for (a, b), v in sorted(g.items()))
    inside = [k for k, v in g.items() if lo <= v <= hi]
    below = [k for k, v in g.items() if v < lo]
    verdict = ("inside the issue's × 3.5–4.5 for every pair" if len(inside) == len(g) else
               "below the issue's × 3.5–4.5 for every pair" if len(below) == len(g) else
               "outside the issue's × 3.5–4.5 for every pair" if not inside else
               "inside the issue's × 3.5–4.5 only for " + ", ".join(f"{a}→{b}" for a, b in inside))
    slots = ", ".join(f"{m4[f'm4-n{n}']['sogp'].get('deleted_slot', '?')} at N = {n}" for n in BUDGETS
                      if f"m4-n{n}" in m4 and "sogp" in m4[f"m4-n{n}"])
    pts = sogp_points(m4, "update_worst")
    fit = ""
    if len(pts) >= 2:
        a, b, share = fit_n2_n(pts)
        fit = (f" A least-squares fit over N = 32–100 gives {a:.1f} N² + {b:.0f} N instructions: {100 * share:.0f} % of "
               f"the update at N = 50 is the O(N) part (the kernel vector, one exp per basis vector; one rsqrt per "
               f"rotation; each row loop's set-up), so a doubling costs less than the × 4 of the N² term alone (in "
               f"this fit the factor tends to 4 from below as N grows). The worst case's deletion slot is the "
               f"lowest one the search finds at each N ({slots}), and a deletion at slot j rotates N − j rows, "
               f"which moves the factors by a few percent"
               + (" (why 32→50 comes out below 16→32)." if g.get((32, 50), 9) < g.get((16, 32), 0) else "."))
    return ("**SOGP whole update against N.** `update worst` is one `Sogp::update` at its worst case, counted "
            "alone (the micro image): the budget full, the sample added and another basis vector deleted at the "
            "lowest slot found, i.e. the O(N²) training work of one sample with both halves in one call (the "
            "flight core splits it over two steps). Growth per doubling of N (M4; 32→50 and 50→100 as "
            f"(c₂/c₁)^(1/log₂(N₂/N₁))): {pairs}: {verdict}.{fit}\n")


def growth(a, b, na, nb):
    """Cost factor per doubling of N between budgets na < nb."""
    return (b / a) ** (1.0 / math.log2(nb / na))


def load_serve(raw_dir, mach):
    """The serve-mode runs of step 5 (run.sh's serve_run JSON), against the period and the target."""
    runs = []
    for name, speed in SERVE_RUNS:
        p = os.path.join(raw_dir, name)
        if not os.path.exists(p):
            raise SystemExit(f"report.py: {p} is missing: step 5 (the serve loop) did not finish")
        d = json.load(open(p))
        t = d["timing"]
        period_us = 1e4 / d.get("speed", speed)
        expected = int(round(d["sim_time_s"] / PERIOD_S))
        runs.append({
            "speed": d.get("speed", speed),
            "period_ms": period_us / 1000,
            "duration_s": d.get("duration_s", d["sim_time_s"]),
            "sim_time_s": d["sim_time_s"],
            "wall_s": d.get("wall_s"),
            "ticks": t["ticks"],
            # The pacer keeps the last SERVE_MAX_SAMPLES latenesses; missed deadlines are all counted.
            "ticks_run": expected,
            "p50_us": t["p50_us"],
            "p99_us": t["p99_us"],
            "max_us": t["max_us"],
            "missed_deadlines": t["missed_deadlines"],
            "p99_pct_of_period": 100.0 * t["p99_us"] / period_us,
            "max_pct_of_period": 100.0 * t["max_us"] / period_us,
            "load_average_1": [d.get("load_average_1_start"), d.get("load_average_1_end")],
        })
    return {
        "measured": {k: mach.get(k) for k in ("date_utc", "commit", "cpu", "cores", "rustc")},
        "command": "target/release/plumb-sitl --instance 9 --speed SPEED --duration SECONDS --stats",
        "target": {"p99_us": TARGET_SERVE_P99_US, "missed_deadlines": TARGET_SERVE_MISSED,
                   "over_s": TARGET_SERVE_S, "at_speed": 1},
        "runs": runs,
    }


def serve_verdict(run):
    """The run against the issue's target, saying over how long it was measured."""
    p99_ok = run["p99_us"] <= TARGET_SERVE_P99_US
    missed_ok = run["missed_deadlines"] <= TARGET_SERVE_MISSED
    v = (f"p99 under 1 ms: {'met' if p99_ok else 'missed'}; 0 missed deadlines: "
         f"{'met' if missed_ok else 'missed (' + fmt(run['missed_deadlines']) + ')'}; over a "
         f"{run['sim_time_s']:g} s run")
    if run["sim_time_s"] < TARGET_SERVE_S:
        v += f", not the target's {TARGET_SERVE_S:g} s"
    if run["speed"] != 1:
        v += f"; at {run['speed']:g}× (the target is stated at real time)"
    return v


def assemble(raw_dir, results_dir, readme, full, steps=None, crit_filter=""):
    ran = set((steps or ("2,3,4,5" + (",1" if full == "1" else ""))).replace(" ", ",").split(","))
    prev_path = os.path.join(results_dir, "results.json")
    prev = json.load(open(prev_path)) if os.path.exists(prev_path) else {}

    def kept(key, step):
        if key not in prev:
            raise SystemExit(f"report.py: step {step} of bench/run.sh did not run and {prev_path} has no "
                             f"'{key}' to keep: run it (bench/run.sh --only {step})")
        return prev[key]

    fresh = json.load(open(os.path.join(raw_dir, "machine.json")))
    # The header's machine is that of the instruction counts and SITL speed; a serve-only run
    # keeps it and records its own in serve_loop.measured.
    mach = fresh if ran & {"1", "2", "3", "4"} or "machine" not in prev else prev["machine"]
    if "2" in ran:
        host = per_call(os.path.join(raw_dir, "host-icount.jsonl"))
        host_work = work_per_call(os.path.join(raw_dir, "host-icount.jsonl"))
    else:
        host = dict(kept("host_callgrind_ir_per_call", 2))
        host_work = prev.get("host_work_per_call", {})
    if "3" in ran:
        m4 = load_m4(raw_dir)
        prof = json.load(open(os.path.join(raw_dir, "m4", "profile.json")))
        syms = json.load(open(os.path.join(raw_dir, "m4", "symbols.json")))
    else:
        m4, prof, syms = kept("m4", 3), kept("m4_profile", 3), kept("m4_image_code_by_crate", 3)
    if "4" in ran:
        sitl = collections.defaultdict(list)
        for d in jsonl(os.path.join(raw_dir, "sitl.jsonl")):
            sitl[(d["scenario"], d["controller"])].append(d["realtime_factor"])
        # Wall clock: other load only slows a run, so the best of the repeats is the machine's speed.
        rtf = {f"{s}/{c}": max(v) for (s, c), v in sitl.items()}
        rtf_median = {f"{s}/{c}": statistics.median(v) for (s, c), v in sitl.items()}
        repeats = min((len(v) for v in sitl.values()), default=0)
        sitl_load = fresh.get("load_average_1_5_15")
    else:
        rtf, rtf_median = kept("sitl_realtime_factor", 4), kept("sitl_realtime_factor_median", 4)
        repeats = prev.get("sitl_repeats", 0)
        # The load when the kept SITL runs started, not now.
        sitl_load = prev.get("sitl_load_average_1_5_15", prev.get("machine", {}).get("load_average_1_5_15"))
    scenarios = list(dict.fromkeys(k.split("/")[0] for k in rtf))
    if "5" in ran:
        serve = load_serve(raw_dir, fresh)
    else:
        serve = prev.get("serve_loop")

    if full == "1" and crit_filter:
        # Only the matching cases ran: they replace theirs, each noting when; the rest are kept.
        crit = json.loads(json.dumps(prev.get("criterion", {"from": None, "cases": {}})))
        measured = criterion_medians(pattern=crit_filter)
        if not measured:
            raise SystemExit(f"report.py: no criterion case under target/criterion matches {crit_filter!r}")
        when = mach["date_utc"] + " " + mach["commit"]
        for k, v in measured.items():
            crit["cases"][k] = {**v, "from": when}
        crit["cases"] = dict(sorted(crit["cases"].items()))
    elif full == "1":
        crit = {"from": mach["date_utc"] + " " + mach["commit"], "cases": criterion_medians()}
    else:
        crit = prev.get("criterion", {"from": None, "cases": {}})

    m50 = m4["m4-n50"]
    steps = m50["steps"]
    cascade = steps["ibks"]
    targets = []

    def target(name, value, limit, unit, lower_is_better=True, why=""):
        ok = value <= limit if lower_is_better else value >= limit
        if ok:
            by = "met"
        elif not unit:
            by = f"missed: {value:.2f} > {limit:g}"
        elif lower_is_better:
            by = f"missed by {value / limit:.1f}× ({fmt(value - limit)} {unit} over)" if value / limit >= 2 else \
                f"missed by {100 * (value / limit - 1):.0f} % ({fmt(value - limit)} {unit} over)"
        else:
            by = f"missed: {value:,.0f} < {limit:,.0f}"
        targets.append({"target": name, "value": value, "limit": limit, "unit": unit, "met": ok,
                        "verdict": by, "why": "" if ok else why})

    pr_ibks = prof.get("ibks", {})
    pr_sogp = prof.get("ibks-sogp", {})
    def callers(p, k=3):
        return ", ".join(f"{n} {100 * v:.0f} %" for n, v in p.get("f64_by_caller", [])[:k])

    why_cascade = (f"f64 soft float inside the f32 cascade: {100 * pr_ibks.get('f64_softfloat_share', 0):.0f} % of its "
                   f"instructions (called from {callers(pr_ibks, 2)}: libm's sinf/cosf evaluate their polynomials in "
                   f"f64), and {100 * pr_ibks.get('f32_minmax_libcall_share', 0):.0f} % in fminf/fmaxf calls "
                   f"(f32::max/min, the clamps, are library calls on ARMv7E-M)")
    sg = m50.get("sogp", {})
    why_sogp = (f"the SOGP work quantum of each step (one per period, O(N²) over the whole budget: update "
                f"{fmt(sg.get('quantum_update', 0))}, deletion {fmt(sg.get('quantum_delete', 0))}, maintenance "
                f"{fmt(sg.get('quantum_maintain', 0))} instructions at N = 50), plus three O(N·D) mean predictions "
                f"({fmt(sg.get('predict_mean', 0))} each)")
    for c in ("pid-sogp", "ibs-sogp", "ibks-sogp"):
        target(f"{c} step, N = 50, mean (M4 instructions)", steps[c]["mean"], TARGET_STEP_SOGP, "instructions",
               why=why_sogp)
        target(f"{c} step, N = 50, worst (M4 instructions)", steps[c]["worst"], TARGET_STEP_SOGP_WORST,
               "instructions", why=why_sogp)
    for c in CONTROLLERS:
        t = m50.get("tick", {}).get(c)
        if t:
            target(f"{c} whole autopilot tick, N = 50, worst (M4 instructions)", t["worst"], TARGET_TICK_WORST,
                   "instructions", why="the flight core's step plus a burst of received commands and parameter "
                                       "requests and the replies and streams sent in the same tick")
    z50 = m50.get("size", {})
    if z50:
        target("FlightCore<50> bytes", z50["core_bytes"], TARGET_CORE_BYTES, "B",
               why="three SOGPs of N² + N(D + 6) scalars each")
        harness = sum(v for k, v in syms.items() if k.startswith("benchmark") or k.startswith("core::fmt"))
        zm = m50.get("size_micro", {})
        micro = (f"; the measurements outside a flight (the SOGP alone at its worst case with the search for it, "
                 f"single flops with f64 in software, signing, the geofence check at its budget, the FPU square "
                 f"root's check) are a second image, bench/m4 --features micro, of {fmt(zm['flash'])} B flash, "
                 f"not counted here" if zm else "")
        target("M4 image flash bytes", z50["flash"], TARGET_FLASH_BYTES, "B",
               why="the flight image holds the whole autopilot (MAVLink endpoint with the common dialect's decode "
                   "and encode of the messages it handles, navigator, board tick), the flight core and the benchmark "
                   "harness, with a vector table of the MPS2 boards' 32 external interrupts; built fat LTO, opt-level \"z\" with plumb-firmware's own code at 3 and plumb-mavlink's "
                   "at \"s\", inline threshold 40 (100 for #[inline] callees, which LLVM ignores in \"z\" code), "
                   "no tail duplication in block placement, opt-level \"z\" for the cold crates (the dialect's "
                   "generated code, heapless, semihosting) and \"s\" for libm; every generic instance (the flight "
                   "core, the SOGP, the autopilot, the tick: generic over N) is compiled in the image's own crate, "
                   "at its opt-level (\"z\"), and with fat LTO the loop unrolling of the whole image follows the "
                   "image's opt-level (off), so the SOGP's O(N²) row loops are non-generic and unrolled by hand "
                   "(firmware/src/sogp/rows.rs; at opt-level 3 throughout the image was 185,956 B with a 69 k "
                   "SOGP step mean), and the flight core's norms use the FPU's square root (math::norm); what "
                   "remains is spread over the tick (the endpoint, the dialect's decoders and the navigator "
                   "inlined in it), the flight core's step and the harness, measured step by step in "
                   "bench/m4/Cargo.toml; LLVM's machine outliner, which \"z\" turns on, left out: see "
                   "bench/m4/.cargo/config.toml); "
                   "code and data by crate (bytes): "
                   + ", ".join(f"{k} {fmt(v)}" for k, v in syms.items())
                   + f"; without the benchmark harness (the canned flight model, the counting and its "
                     f"semihosting output) a board image would be about {(z50['flash'] - harness) / 1024:.0f} KiB"
                   + micro)
    target("cascade alone (ibks) mean (M4 instructions)", cascade["mean"], TARGET_CASCADE, "instructions",
           why=why_cascade)
    target("cascade alone (ibks) worst (M4 instructions)", cascade["worst"], TARGET_CASCADE, "instructions",
           why=why_cascade)
    for c in CONTROLLERS:
        s = steps[c]
        target(f"{c} worst/mean step (M4)", s["worst"] / s["mean"], TARGET_WORST_OVER_MEAN, "",
               why="the quanta differ: a deletion at slot j costs O((N − j)²) rotations, a maintenance "
                   "quantum less than an update, and the mean predictions grow with the set (" +
                   fmt(steps["ibks-sogp"]["hover_mean"]) + " a step in the first second of hover against a mean of " +
                   fmt(steps["ibks-sogp"]["mean"]) + " for ibks-sogp)" if "sogp" in c else "")
    gr = []
    # Least-squares fit of the update quantum, a N² + b N, over the budgets from 32 up: the linear
    # term is what pulls the growth per doubling below 4.
    pts = sogp_points(m4, "quantum_update")
    linear_why = "the O(N) terms (kernel vector: one exp per basis vector; one rsqrt per rotation; the set-up of each row loop) still weigh"
    if len(pts) >= 2:
        a, b, share = fit_n2_n(pts)
        linear_why = (f"a linear term: the update quantum fits {a:.1f} N² + {b:.0f} N instructions (N = 32–100), so "
                      f"{100 * share:.0f} % of it at N = 50 is O(N): the kernel vector (one exp per basis vector), one "
                      f"rsqrt per rotation and the set-up of each of the seven O(N²) row loops; the cost is O(N²) with "
                      f"a large linear part, not worse than O(N²)")
    # The SOGP's own share of the step, the N-independent cascade taken out: the mean step of
    # each SOGP configuration minus that of the same law without the SOGP (same canned flight),
    # averaged over the three laws. What is left is the three mean predictions (O(N·D)) and the
    # one work quantum of the step (O(N²) with its O(N) terms).
    def sogp_part(n):
        st = m4[f"m4-n{n}"]["steps"]
        d = [st[c]["mean"] - st[c.removesuffix("-sogp")]["mean"] for c in CONTROLLERS
             if c.endswith("-sogp") and c in st and c.removesuffix("-sogp") in st]
        return sum(d) / len(d) if d else None
    for n in BUDGETS:
        if f"m4-n{n}" in m4 and sogp_part(n) is not None:
            m4[f"m4-n{n}"]["sogp"]["step_sogp_part"] = round(sogp_part(n))
    for kind in ("update_worst", "quantum_update", "predict", "step_sogp_part"):
        vals = {n: m4[f"m4-n{n}"]["sogp"][kind] for n in BUDGETS
                if f"m4-n{n}" in m4 and kind in m4[f"m4-n{n}"]["sogp"]}
        for a, b in zip(BUDGETS, BUDGETS[1:]):
            if a in vals and b in vals:
                g = growth(vals[a], vals[b], a, b)
                gr.append({"kind": kind, "from": a, "to": b, "per_doubling": g})
                ok = TARGET_GROWTH[0] <= g <= TARGET_GROWTH[1]
                targets.append({"target": f"SOGP {kind} growth per doubling of N, {a}→{b} (M4)", "value": g,
                                "limit": TARGET_GROWTH, "unit": "×", "met": ok,
                                "verdict": "met" if ok else f"{g:.2f}× is outside {TARGET_GROWTH[0]}–{TARGET_GROWTH[1]}×",
                                "why": "" if ok else linear_why})
    sogp_rtf = [v for k, v in rtf.items() if k.endswith("-sogp")]
    if sogp_rtf:
        worst_key = min((k for k in rtf if k.endswith("-sogp")), key=lambda k: rtf[k])
        load = (sitl_load or [float("nan")])[0]
        sc, c = worst_key.split("/")
        step_ir = host.get(f"step/n50/{c}", float("nan"))
        plant_ir = 10 * host.get("plant/rk4_step", float("nan"))
        target(f"headless SITL real-time factor with SOGP (slowest: {worst_key})", rtf[worst_key], TARGET_RTF, "×",
               lower_is_better=False,
               why=f"per simulated 10 ms the host runs the step ({fmt(step_ir)} instructions for {c} on the canned "
                   f"flight, more with the larger GP sets of the payload scenarios) and ten RK4 plant steps "
                   f"({fmt(plant_ir)}), then logs a row; and this is wall-clock time on a shared machine "
                   f"({mach.get('cores')} cores, load average {load:.1f} at the start)")
    real_time = [r for r in (serve or {}).get("runs", []) if r["speed"] == 1]
    if real_time:
        r = real_time[0]
        over = f"{r['sim_time_s']:g} s run; the target is stated over {TARGET_SERVE_S:g} s"
        loads = [x for x in r["load_average_1"] if x is not None]
        why = (f"wall-clock pacing (thread::sleep to each deadline) on a shared machine "
               f"({serve['measured'].get('cores')} cores, 1-minute load average "
               + "–".join(f"{x:.1f}" for x in loads) + " during the run): a tick wakes late when the "
               "scheduler runs something else first")
        target(f"serve mode p99 tick lateness at real time, µs, under 1 ms ({over})", r["p99_us"],
               TARGET_SERVE_P99_US, "µs",
               why=why)
        ok = r["missed_deadlines"] <= TARGET_SERVE_MISSED
        targets.append({"target": f"serve mode missed deadlines at real time, 0 ({over})", "value": r["missed_deadlines"],
                        "limit": TARGET_SERVE_MISSED, "unit": "deadlines", "met": ok,
                        "verdict": "met" if ok else f"missed: {fmt(r['missed_deadlines'])} of {fmt(r['ticks_run'])} ticks",
                        "why": "" if ok else why})

    results = {
        "machine": mach,
        "budgets": {"period_s": PERIOD_S, "m4_hz": M4_HZ, "m4_instructions_per_period": M4_BUDGET,
                    "target_step_sogp": TARGET_STEP_SOGP, "target_step_sogp_worst": TARGET_STEP_SOGP_WORST,
                    "target_cascade": TARGET_CASCADE, "target_tick_worst": TARGET_TICK_WORST,
                    "target_core_bytes": TARGET_CORE_BYTES,
                    "target_flash_bytes": TARGET_FLASH_BYTES},
        "method": {
            "cortex_m": "QEMU 'mps2-an386' (Cortex-M4F) and 'mps2-an500' (Cortex-M7), -icount shift=7: "
                        "every instruction advances virtual time by 128 ns; the CMSDK APB timer (25 MHz) "
                        "is read around each FlightCore::step and ticks/3.2 gives the count, calibrated "
                        "at start-up on a loop of known length; exact to the instruction. Instructions, "
                        "not cycles.",
            "host": "valgrind --tool=callgrind, Ir collected only inside plumb_icount_region (inclusive), "
                    "divided by the number of calls; bench profile (opt-level 3, thin LTO).",
            "whole_tick": "bench/m4/src/tick.rs: firmware::tick::BoardLoop::tick with the plumb-mavlink "
                          "Autopilot<N> on two links, 12 s from the ground: a scripted ground station sends "
                          "heartbeats, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, PARAM_REQUEST_LIST, a 4-waypoint "
                          "mission upload (answering the vehicle's requests), ARM, TAKEOFF, MISSION_START and two "
                          "bursts of 20 PARAM_REQUEST_READs; the tick is counted whole, and its receive, step "
                          "(navigator + core) and transmit inside it.",
            "canned_flight": "bench/canned.rs: 9 s closed-loop flight of a small f32 model with a 10 kg "
                             "payload on a 0.5 m elastic cable; hover 1 s, then steps N 3 m, up 2 m, E 2 m, "
                             "back home.",
        },
        "m4": m4,
        "m4_profile": prof,
        "m4_image_code_by_crate": syms,
        "sogp_growth": gr,
        "host_callgrind_ir_per_call": {k: round(v) for k, v in host.items()},
        "host_work_per_call": host_work,
        "criterion": crit,
        "sitl_realtime_factor": rtf,
        "sitl_realtime_factor_median": rtf_median,
        "sitl_repeats": repeats,
        "sitl_load_average_1_5_15": sitl_load,
        "serve_loop": serve,
        "skipped": {},
        "targets": targets,
    }
    os.makedirs(results_dir, exist_ok=True)
    with open(os.path.join(results_dir, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
        f.write("\n")

    md = markdown(results, scenarios)
    with open(os.path.join(results_dir, "results.md"), "w") as f:
        f.write(md["full"])
    if readme and os.path.exists(readme):
        text = open(readme).read()
        block = README_BEGIN + "\n" + md["summary"] + README_END
        if README_BEGIN in text and README_END in text:
            a = text.index(README_BEGIN)
            b = text.index(README_END) + len(README_END)
            text = text[:a] + block + text[b:]
        else:
            text = text.rstrip("\n") + "\n\n## Loop timing\n\n" + block + "\n"
        with open(readme, "w") as f:
            f.write(text)
    print(md["full"])


def gate(jsonl, limit, tick_limit):
    """Exit 1 if a configuration's worst M4 step in JSONL (one image's output) exceeds LIMIT, or its
    worst whole autopilot tick exceeds TICK_LIMIT, or the flight image's flash exceeds
    TARGET_FLASH_BYTES (issue 10's 128 KiB); or if the image's self-checks failed (the FPU
    square root against libm's, the signing case's verdicts)."""
    worst = {}
    tick = {}
    flash = None
    for line in open(jsonl):
        line = line.strip()
        if line.startswith("{"):
            d = json.loads(line)
            if d.get("kind") == "step":
                worst[d["controller"]] = d["worst"]
            elif d.get("kind") == "tick":
                tick[d["controller"]] = d["worst"]
            elif d.get("kind") == "size":
                flash = d["vector_table"] + d["text"] + d["rodata"] + d["data"]
            elif d.get("kind") == "panic":
                sys.exit(f"bench gate: the M4 image panicked: {d.get('msg')}")
            elif d.get("kind") == "sqrt_check" and d["mismatches"] != 0:
                sys.exit(f"bench gate: math::sqrt (vsqrt.f32) differs from libm's sqrtf on {d['mismatches']} of "
                         f"{d['checked']} inputs")
            elif d.get("kind") == "signing" and not (d["verify_ok"] and d["replay_refused"]):
                sys.exit(f"bench gate: the signing case did not accept the signed frame and refuse its replay: {d}")
    if sorted(worst) != sorted(CONTROLLERS):
        sys.exit(f"bench gate: expected the six configurations, got {sorted(worst)}")
    if sorted(tick) != sorted(CONTROLLERS):
        sys.exit(f"bench gate: expected the whole tick of the six configurations, got {sorted(tick)}")
    bad = {c: w for c, w in worst.items() if w > limit}
    bad_tick = {c: w for c, w in tick.items() if w > tick_limit}
    for c in CONTROLLERS:
        print(f"  {c:10s} flight core worst {worst[c]:>9,} instructions {'> ' if c in bad else '<='} {limit:,}; "
              f"whole tick worst {tick[c]:>9,} {'> ' if c in bad_tick else '<='} {tick_limit:,}")
    if flash is None:
        sys.exit("bench gate: the flight image reported no size")
    print(f"  flight image flash {flash:>9,} B {'> ' if flash > TARGET_FLASH_BYTES else '<='} {TARGET_FLASH_BYTES:,}")
    if flash > TARGET_FLASH_BYTES:
        bad_flash = [f"flight image flash {flash:,} B"]
    else:
        bad_flash = []
    if bad or bad_tick or bad_flash:
        sys.exit("bench gate: over the limit: "
                 + ", ".join([f"{c} flight core {w:,}" for c, w in bad.items()]
                             + [f"{c} whole tick {w:,}" for c, w in bad_tick.items()] + bad_flash))
    print("bench gate: passed")


def tick_tables(m4):
    """The whole autopilot tick against the flight core alone, every configuration and N, M4 and M7."""
    s = []
    if not m4.get("m4-n50", {}).get("tick"):
        return s
    t50 = m4["m4-n50"]["tick"]
    any_t = next(iter(t50.values()))
    s.append(f"**The whole autopilot tick** (`bench/m4/src/tick.rs`): what a board runs every 10 ms, "
             f"`firmware::tick::BoardLoop::tick` with the `plumb-mavlink` `Autopilot<N>` on two links, "
             f"{any_t['ticks'] // 100} s from the ground (the canned model with a ground plane): a scripted ground "
             f"station sends a HEARTBEAT a second on both links, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL and "
             f"PARAM_REQUEST_LIST (the whole table then streams out, paced), a 4-waypoint mission upload (each "
             f"MISSION_ITEM_INT answers the vehicle's request), ARM, TAKEOFF, MISSION_START, and at 3 s and 7 s a "
             f"burst of 20 PARAM_REQUEST_READs in one chunk; {fmt(any_t['rx_bytes'])} bytes in, "
             f"{fmt(any_t['tx_bytes'])} out over the flight. Flight core: `FlightCore::step` alone on the canned "
             f"flight (the tables above); tick: the whole `BoardLoop::tick` (receive, navigator, core, motors, "
             f"transmit). Instructions, mean / p99 / worst; gate: tick worst ≤ {fmt(TARGET_TICK_WORST)} at N = 50 "
             f"on the M4F.\n")
    s.append("| N | configuration | M4F flight core | M4F whole tick | M7 flight core | M7 whole tick |")
    s.append("|---:|---|---|---|---|---|")
    mwp = lambda d: f"{fmt(d['mean'])} / {fmt(d['p99'])} / {fmt(d['worst'])}" if d else "–"
    for n in BUDGETS:
        a, b = m4.get(f"m4-n{n}", {}), m4.get(f"m7-n{n}", {})
        for c in CONTROLLERS:
            s.append(f"| {n} | {c} | {mwp(a.get('steps', {}).get(c))} | {mwp(a.get('tick', {}).get(c))} | "
                     f"{mwp(b.get('steps', {}).get(c))} | {mwp(b.get('tick', {}).get(c))} |")
    s.append("")
    s.append("Inside the tick (M4F, N = 50; mean / worst): receive (`Stack::receive`, every chunk), step (the "
             "navigator and the core, as the autopilot runs them), transmit (replies, parameters and streams due); "
             "the worst tick's period; the stack the tick used (painted); the most bytes in and out in one tick.\n")
    s.append("| configuration | receive | step (navigator + core) | transmit | worst tick at | tick stack | "
             "bytes in / out, busiest tick |")
    s.append("|---|---|---|---|---:|---:|---|")
    for c in CONTROLLERS:
        t = t50.get(c)
        if t:
            s.append(f"| {c} | {fmt(t['receive_mean'])} / {fmt(t['receive_worst'])} | {fmt(t['step_mean'])} / "
                     f"{fmt(t['step_worst'])} | {fmt(t['transmit_mean'])} / {fmt(t['transmit_worst'])} | "
                     f"{t['worst_k'] / 100:.2f} s | {t['stack_bytes'] / 1024:.1f} KiB | "
                     f"{fmt(t['rx_max_tick'])} / {fmt(t['tx_max_tick'])} |")
    s.append("")
    sg = {cpu: m4.get(f"{cpu}-n50", {}).get("signing") for cpu in ("m4", "m7")}
    if sg["m4"]:
        g = sg["m4"]
        m7 = sg["m7"] or {}
        s.append(f"**MAVLink 2 signing** (`plumb_mavlink::signing`, SHA-256 of `sha2` without default features, its "
                 f"compact software rounds; issue 11): one {g['message']} ({g['payload_bytes']}-byte payload, two "
                 f"SHA-256 blocks), instructions on the M4F / M7. The verify is what every signed frame received "
                 f"costs, once per frame in `Stack::receive`; a replay is refused only after the same hash.\n")
        s.append("| operation | M4F | M7 |")
        s.append("|---|---:|---:|")
        for k, label in (("verify", "verify a signed frame (accepted)"), ("verify_replay", "verify the same frame again (a replay: refused)"),
                         ("sign", "sign an outgoing frame")):
            s.append(f"| {label} | {fmt(g[k])} | {fmt(m7[k]) if k in m7 else '–'} |")
        s.append("")
        if not (g.get("verify_ok") and g.get("replay_refused")):
            s.append("**The signing case did not verify as it should** (accepted frame, refused replay): see the raw output.\n")
    s.append("Memory of the image (M4F; flash: the flight image, vector table + `.text` + `.rodata` + `.data`, the "
             "harness's canned model and counting included; the micro image beside it holds the measurements outside "
             "a flight (the SOGP alone, flops, signing, fence, sqrt check); static RAM: `.data` + `.bss`, the "
             "benchmark's own buffers included; a board holds the autopilot and the tick's stack):\n")
    s.append("| N | flash | micro image flash | static RAM of the image | `Autopilot<N>` | `FlightCore<N>` | tick stack "
             "| core step stack | autopilot + tick stack |")
    s.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in BUDGETS:
        z = m4.get(f"m4-n{n}", {}).get("size")
        if not z or "autopilot_bytes" not in z:
            continue
        st = m4[f"m4-n{n}"]["steps"]["ibks-sogp"]["stack_bytes"]
        zm = m4[f"m4-n{n}"].get("size_micro")
        s.append(f"| {n} | {fmt(z['flash'])} B | {fmt(zm['flash']) + ' B' if zm else '–'} | {z['ram_static'] / 1024:.1f} KiB | "
                 f"{z['autopilot_bytes'] / 1024:.1f} KiB | {z['core_bytes'] / 1024:.1f} KiB | "
                 f"{z['tick_stack_bytes'] / 1024:.1f} KiB | {st / 1024:.1f} KiB | {z['board_ram'] / 1024:.1f} KiB |")
    s.append("")
    return s


def ns_text(ns):
    return f"{ns / 1000:.2f} µs" if ns >= 1000 else f"{ns:.0f} ns"


def markdown(r, scenarios):
    m4, mach = r["m4"], r["machine"]
    m50 = m4["m4-n50"]
    B = M4_BUDGET
    host = r["host_callgrind_ir_per_call"]
    crit = r["criterion"].get("cases", {})
    s = []
    s.append(f"Measured {mach['date_utc']} UTC at `{mach['commit']}`, {mach['rustc']}, {mach['qemu'].split('(')[0].strip()}; "
             f"host {mach['cpu']}. Full figures: `bench/results/results.md`.\n")
    s.append(f"**Cortex-M4F instructions per 100 Hz step** (QEMU mps2-an386; canned 9 s flight; SOGP budget N = 50). "
             f"Budget: {fmt(B)} instructions in 10 ms at 168 MHz, one instruction per cycle. Host: callgrind "
             f"instructions and criterion median of the same step"
             + (f" ({r['criterion']['from']})" if crit else " (not measured yet: `bench/run.sh --full`)") + ".\n")
    s.append("| configuration | M4 mean | M4 p99 | M4 worst | worst/mean | M4 mean, % of 10 ms | M4 worst, % of 10 ms "
             "| M7 mean | host Ir | host median, % of 10 ms |")
    s.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for c in CONTROLLERS:
        d = m50["steps"][c]
        m7 = m4.get("m7-n50", {}).get("steps", {}).get(c)
        cr = crit.get(f"step/n50/{c}")
        s.append(f"| {c} | {fmt(d['mean'])} | {fmt(d['p99'])} | {fmt(d['worst'])} | {d['worst'] / d['mean']:.2f} | "
                 f"{pct(d['mean'], B)} | {pct(d['worst'], B)} | {fmt(m7['mean']) if m7 else '–'} | "
                 f"{fmt(host.get(f'step/n50/{c}', float('nan')))} | "
                 + (f"{ns_text(cr['median_ns'])}, {100 * cr['median_ns'] / (PERIOD_S * 1e9):.3f} %" if cr else "–") + " |")
    s.append("")
    s.append("**SOGP budget N** (Cortex-M4F). Step: `ibks-sogp` on the canned flight (mean / p99 / worst). SOGP "
             "alone, one GP at a full budget: the mean prediction the step uses (O(N·D)), the full prediction with "
             "the variance, and the three work quanta of `gp_obs` (one per step: an update, the deletion it leaves "
             "pending on a full set, or a diag-Q maintenance quantum); the whole update (both halves in one call) "
             "for reference. Estimate: cascade worst + 3 mean predictions + the largest quantum, the worst a step "
             "can do. RAM: the core's state (a static) plus the step's stack.\n")
    s.append("| N | step mean | step p99 | step worst | predict mean | predict with var | quantum: update | deletion "
             "| maintenance | whole update | worst-case estimate | estimate, % of 10 ms | flash | `FlightCore<N>` "
             "| step stack | host Ir, whole update |")
    s.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in BUDGETS:
        k = f"m4-n{n}"
        if k not in m4:
            continue
        d, g, z = m4[k]["steps"]["ibks-sogp"], m4[k]["sogp"], m4[k]["size"]
        quanta = [g.get(q, 0) for q in ("quantum_update", "quantum_delete", "quantum_maintain")]
        est = m4[k]["steps"]["ibks"]["worst"] + 3 * g.get("predict_mean", g["predict"]) + max(quanta)
        s.append(f"| {n} | {fmt(d['mean'])} | {fmt(d['p99'])} | {fmt(d['worst'])} | {fmt(g.get('predict_mean', 0))} | "
                 f"{fmt(g['predict'])} | {fmt(quanta[0])} | {fmt(quanta[1])} | {fmt(quanta[2])} | "
                 f"{fmt(g['update_worst'])} | {fmt(est)} | {pct(est, B)} | {z['flash'] / 1024:.1f} KiB | "
                 f"{z['core_bytes'] / 1024:.1f} KiB | {d['stack_bytes'] / 1024:.1f} KiB | "
                 f"{fmt(host.get(f'sogp_update_worst/n{n}', float('nan')))} |")
    s.append("")
    s.append("Every SOGP configuration at each N (M4 instructions per step, mean / p99 / worst):\n")
    s.append("| N | " + " | ".join(c for c in CONTROLLERS if "sogp" in c) + " |")
    s.append("|---:|" + "---|" * 3)
    for n in BUDGETS:
        k = f"m4-n{n}"
        if k not in m4:
            continue
        st = m4[k]["steps"]
        s.append(f"| {n} | " + " | ".join(f"{fmt(st[c]['mean'])} / {fmt(st[c]['p99'])} / {fmt(st[c]['worst'])}"
                                          for c in CONTROLLERS if "sogp" in c) + " |")
    s.append("")
    gr = r["sogp_growth"]
    if gr:
        s.append("SOGP cost per doubling of N (M4; target × 3.5–4.5; between budgets that are not a doubling, "
                 "(c₂/c₁)^(1/log₂(N₂/N₁))): " + "; ".join(
            f"{g['kind'].replace('_', ' ')} {g['from']}→{g['to']} × {g['per_doubling']:.2f}" for g in gr) + ". "
                 "*step sogp part*: the SOGP's own share of the flight-core step, the mean step of each SOGP "
                 "configuration minus the mean step of the same law without it (the N-independent cascade), "
                 "averaged over the three laws.\n")
        s.append(whole_update_growth(m4, gr))
    s.append("**The M4 against the M7** (mps2-an500, `-C target-cpu=cortex-m7`). The SOGP runs in f32 on both "
             "(`Sogp<N, D, f32>`; the f64 oracle is `Sogp<N, D, f64>`, or the `sogp-f64` feature for the flight core). "
             "For reference, the M4's FPU is single precision, so each f64 operation is a call into "
             f"compiler_builtins: f64 add ≈ {m50['flops']['f64_add']:.0f}, mul ≈ {m50['flops']['f64_mul']:.0f}, "
             f"exp ≈ {m50['flops']['f64_exp']:.0f} instructions on the M4 against ≈ "
             f"{m4.get('m7-n50', m50)['flops']['f64_add']:.0f}, {m4.get('m7-n50', m50)['flops']['f64_mul']:.0f}, "
             f"{m4.get('m7-n50', m50)['flops']['f64_exp']:.0f} on the M7 (chain of dependent operations, loop included).\n")
    s.append("| N | ibks-sogp mean, M4 | M7 | M4/M7 | worst, M4 | M7 | SOGP worst update, M4 | M7 | M4/M7 |")
    s.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in BUDGETS:
        a, b = m4.get(f"m4-n{n}"), m4.get(f"m7-n{n}")
        if not (a and b):
            continue
        sa, sb = a["steps"]["ibks-sogp"], b["steps"]["ibks-sogp"]
        ua, ub = a["sogp"]["update_worst"], b["sogp"]["update_worst"]
        s.append(f"| {n} | {fmt(sa['mean'])} | {fmt(sb['mean'])} | {sa['mean'] / sb['mean']:.1f} | {fmt(sa['worst'])} | "
                 f"{fmt(sb['worst'])} | {fmt(ua)} | {fmt(ub)} | {ua / ub:.1f} |")
    s.append("")
    s.extend(tick_tables(m4))
    s.append("")
    s.append("**Targets** (reported; `tests/run.sh` gates the worst M4 step of every configuration at N = 50, "
             f"`bench/run.sh --gate`, ≤ {fmt(TARGET_STEP_SOGP_WORST)} instructions, and the worst whole tick, "
             f"≤ {fmt(TARGET_TICK_WORST)}):\n")
    s.append("| target | measured | verdict |")
    s.append("|---|---:|---|")
    for t in r["targets"]:
        v = t["value"]
        vs = f"{v:.2f}" if isinstance(v, float) and v < 100 else fmt(v)
        s.append(f"| {t['target']} | {vs} | {t['verdict']} |")
    s.append("")
    whys = list(dict.fromkeys(t["why"] for t in r["targets"] if t["why"]))
    if whys:
        s.append("What dominates where a target is missed (M4 instruction profile, `results.md`):\n")
        for w in whys:
            s.append(f"- {w}.")
        s.append("")
    rtf = r["sitl_realtime_factor"]
    load = r.get("sitl_load_average_1_5_15") or [float("nan")] * 3
    s.append(f"**SITL speed**: headless `plumb-sitl run`, real-time factor, best of {r.get('sitl_repeats', '?')} runs (target ≥ {TARGET_RTF:.0f}× "
             f"with SOGP; wall clock, so it moves with the machine: {mach['cores']} cores, load average "
             f"{load[0]:.1f} when the run started):\n")
    s.append("| scenario | " + " | ".join(CONTROLLERS) + " |")
    s.append("|---|" + "---:|" * len(CONTROLLERS))
    for sc in scenarios:
        s.append(f"| {sc} | " + " | ".join(f"{rtf.get(f'{sc}/{c}', float('nan')):,.0f}×" for c in CONTROLLERS) + " |")
    s.append("")
    sv = r.get("serve_loop")
    if sv:
        ms = sv["measured"]
        s.append(f"**Real-time serve loop**: `plumb-sitl --instance 9 --speed x --duration s --stats` serving the "
                 f"vehicle over UDP, on the ground, no ground station connected. Lateness: how late each tick woke "
                 f"after its deadline (`deadline += period`, `thread::sleep`); a missed deadline: a tick whose work "
                 f"ended after its deadline. Target (reported, not gated): 0 missed deadlines and p99 lateness "
                 f"under 1 ms over {TARGET_SERVE_S / 60:g} minutes at real time; "
                 f"`BENCH_SERVE_S={TARGET_SERVE_S:g} bench/run.sh --only serve` measures it over that length. "
                 f"Measured {ms.get('date_utc')} UTC at `{ms.get('commit')}` (wall clock, {ms.get('cores')} cores "
                 f"shared with other work).\n")
        s.append("| speed | tick period | simulated / wall | ticks | p50 | p99 | max | p99, % of period "
                 "| max, % of period | missed deadlines | against the target |")
        s.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        for x in sv["runs"]:
            wall = f"{x['wall_s']:.0f} s" if x.get("wall_s") is not None else "–"
            ticks = fmt(x["ticks"]) + (f" (last of {fmt(x['ticks_run'])})" if x["ticks"] < x["ticks_run"] else "")
            s.append(f"| {x['speed']:g}× | {x['period_ms']:g} ms | {x['sim_time_s']:g} s / {wall} | {ticks} | "
                     f"{fmt(x['p50_us'])} µs | {fmt(x['p99_us'])} µs | {fmt(x['max_us'])} µs | "
                     f"{x['p99_pct_of_period']:.1f} % | {x['max_pct_of_period']:.1f} % | {fmt(x['missed_deadlines'])} "
                     f"of {fmt(x['ticks_run'])} | {serve_verdict(x)} |")
        s.append("")
    else:
        s.append("**Real-time serve loop**: not measured yet (`bench/run.sh --only serve`).\n")
    work = r.get("host_work_per_call", {})
    mav = [k for k in MAVLINK_CASES if k in host]
    if mav:
        enc = work.get("mavlink_encode_telemetry", {})
        froms = sorted({crit[k]["from"] for k in mav if k in crit and crit[k].get("from")})
        s.append("**MAVLink telemetry set** (host, callgrind and criterion; on the Cortex-M images it is part of the "
                 "whole tick above). An `Autopilot` (default parameters, N = 50) at rest on the ground for 3 s of "
                 "100 Hz steps and transmits, then one `transmit` at an instant every default stream is due "
                 "(13 streams, 15 messages with the three NAMED_VALUE_FLOATs, on each of the two links): "
                 + (f"{fmt(enc['frames'])} frames, {fmt(enc['bytes'])} bytes a set, "
                    f"{enc['bytes'] / max(enc['frames'], 1):.0f} bytes a frame. " if enc else "")
                 + "Decode: a fresh `FrameReader` (the resynchronising reader) takes those bytes as one chunk and "
                 "`Frame::decode` turns every frame into a typed message"
                 + (f"; criterion medians of {', '.join(froms)}" if froms else "") + ".\n")
        s.append("| case | one call | frames | bytes | host Ir | Ir per byte | host median | median, % of 10 ms |")
        s.append("|---|---|---:|---:|---:|---:|---:|---:|")
        for k in mav:
            w, cr = work.get(k, {}), crit.get(k)
            frames, b = w.get("frames"), w.get("bytes")
            cells = [f"`{k}`", MAVLINK_CASES[k], fmt(frames) if frames else "–", fmt(b) if b else "–",
                     fmt(host[k]), f"{host[k] / b:.1f}" if b else "–",
                     ns_text(cr["median_ns"]) if cr else "–",
                     f"{100 * cr['median_ns'] / (PERIOD_S * 1e9):.3f} %" if cr else "–"]
            s.append("| " + " | ".join(cells) + " |")
        s.append("")
    if r["skipped"]:
        s.append("**Skipped**: " + "; ".join(r["skipped"].values()) + ".\n")
    summary = "\n".join(s) + "\n"

    f = ["# Loop timing: full results", "", "Written by `bench/run.sh`; the README's \"Loop timing\" section is the "
         "first part of this file.", ""] + list(s)
    f.append("## Cortex-M4 instruction profile\n")
    f.append("Deterministic PC sampling every 997 timer ticks (≈ 311 instructions) inside the step, canned flight, "
             "N = 50; shares of the step's instructions. \"By caller\" attributes each sample in an f64 soft-float "
             "routine to the function that called it (frame record).\n")
    for c, p in r["m4_profile"].items():
        f.append(f"- `{c}` ({p['samples']:,} samples): f64 soft float {100 * p['f64_softfloat_share']:.1f} %, "
                 f"fminf/fmaxf calls {100 * p['f32_minmax_libcall_share']:.1f} %.")
        f.append("  - by function: " + "; ".join(f"`{n}` {100 * v:.1f} %" for n, v in p["self"][:10]))
        f.append("  - f64 soft float by caller: " + "; ".join(f"`{n}` {100 * v:.1f} %" for n, v in p["f64_by_caller"][:6]))
    f.append("")
    f.append("## Cortex-M4 per configuration and N\n")
    f.append("| image | configuration | mean | hover mean | p50 | p99 | worst | worst at step | basis vectors | updates |")
    f.append("|---|---|---:|---:|---:|---:|---:|---:|---|---:|")
    for k, rec in m4.items():
        for c in CONTROLLERS:
            d = rec["steps"].get(c)
            if d:
                f.append(f"| {k} | {c} | {fmt(d['mean'])} | {fmt(d['hover_mean'])} | {fmt(d['p50'])} | {fmt(d['p99'])} | "
                         f"{fmt(d['worst'])} | {d['worst_k']} | {d['basis']} | {d['updates']} |")
    f.append("")
    f.append("## Operation costs\n")
    f.append("Instructions per operation in a chain of 64 dependent operations (loop and a spill included).\n")
    f.append("| op | M4 | M7 |")
    f.append("|---|---:|---:|")
    for op, v in m50["flops"].items():
        m7 = m4.get("m7-n50", {}).get("flops", {}).get(op, float("nan"))
        f.append(f"| {op} | {v:.1f} | {m7:.1f} |")
    if "fence" in m50:
        m7 = m4.get("m7-n50", {}).get("fence", {}).get("check", float("nan"))
        f.append(f"| geofence check, {m50['fence']['shapes']} shapes / 64 vertices + GF_MAX_* (one call) | "
                 f"{m50['fence']['check']:.0f} | {m7:.0f} |")
    f.append("")
    z = m50["size"]
    f.append("## Image size\n")
    zm = m50.get("size_micro")
    f.append(f"M4 flight image, N = 50: flash {fmt(z['flash'])} B (vector table {fmt(z['vector_table'])}, .text "
             f"{fmt(z['text'])}, .rodata {fmt(z['rodata'])}, .data {fmt(z['data'])}); static RAM {fmt(z['ram_static'])} B, "
             f"of which `FlightCore<50>` {fmt(z['core_bytes'])} B (one `Sogp<50, 5>` {fmt(z['sogp_bytes'])} B) and the "
             f"benchmark's own buffers {fmt(z['bench_statics_bytes'])} B. Code and data by crate (bytes): "
             + ", ".join(f"{k} {fmt(v)}" for k, v in r["m4_image_code_by_crate"].items()) + "."
             + (f" The micro image (the SOGP alone, flops, signing, fence, sqrt check; bench/m4 --features micro): "
                f"flash {fmt(zm['flash'])} B (.text {fmt(zm['text'])}, .rodata {fmt(zm['rodata'])})." if zm else "")
             + "\n")
    fits = [(n, m4[f"m4-n{n}"]["size"]["core_bytes"] + m4[f"m4-n{n}"]["steps"]["ibks-sogp"]["stack_bytes"])
            for n in BUDGETS if f"m4-n{n}" in m4]
    ok = [(n, b) for n, b in fits if b <= 192 * 1024]
    f.append("State + step stack: "
             + ", ".join(f"N = {n}: {b / 1024:.0f} KiB" for n, b in fits) + "; on a 192 KB STM32F405 "
             + (f"that leaves N ≤ {ok[-1][0]}.\n" if ok else "no budget fits.\n"))
    f.append("## Host instruction counts\n")
    f.append("callgrind Ir per call, bench profile; the regression baseline is `bench/baseline/host-icount.json`.\n")
    f.append("| case | Ir |")
    f.append("|---|---:|")
    for k, v in host.items():
        f.append(f"| {k} | {fmt(v)} |")
    f.append("")
    f.append("## Host wall clock\n")
    if crit:
        f.append(f"criterion medians ({r['criterion']['from']}), budget 10 ms; `step/*` are per step of the canned "
                 "flight (replayed open loop).\n")
        f.append("| case | median | 95 % interval | % of 10 ms |")
        f.append("|---|---:|---:|---:|")
        for k, v in crit.items():
            ns = v["median_ns"]
            f.append(f"| {k} | {ns_text(ns)} | {ns_text(v['ci95_ns'][0])}–{ns_text(v['ci95_ns'][1])} | "
                     f"{100 * ns / (PERIOD_S * 1e9):.4f} % |")
        f.append("")
        later = collections.defaultdict(list)
        for k, v in crit.items():
            if v.get("from"):
                later[v["from"]].append(k)
        for when, ks in later.items():
            f.append(f"Measured on their own ({when}, `BENCH_CRITERION_FILTER`): " + ", ".join(ks) + ".\n")
    else:
        f.append("Not measured yet: `bench/run.sh --full`.\n")
    f.append(f"## SITL real-time factor, median of {r.get('sitl_repeats', '?')}\n")
    med = r["sitl_realtime_factor_median"]
    f.append("| scenario | " + " | ".join(CONTROLLERS) + " |")
    f.append("|---|" + "---:|" * len(CONTROLLERS))
    for sc in scenarios:
        f.append(f"| {sc} | " + " | ".join(f"{med.get(f'{sc}/{c}', float('nan')):,.0f}×" for c in CONTROLLERS) + " |")
    f.append("")
    f.append("## Method\n")
    for k, v in r["method"].items():
        f.append(f"- {k}: {v}")
    f.append("")
    return {"summary": summary, "full": "\n".join(f) + "\n"}


def main(argv):
    if len(argv) < 2:
        print(__doc__)
        return 2
    cmd, args = argv[1], argv[2:]
    if cmd == "machine":
        machine()
    elif cmd == "profile":
        profile(*args)
    elif cmd == "symbols":
        symbols(*args)
    elif cmd == "check":
        check(*args)
    elif cmd == "baseline":
        baseline(*args)
    elif cmd == "assemble":
        assemble(*args)
    elif cmd == "gate":
        gate(args[0], int(args[1]), int(args[2]))
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
