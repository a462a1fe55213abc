#!/usr/bin/env bash
# Loop-timing benchmarks of the Plumb flight core: what one 100 Hz step costs.
#
#   bench/run.sh                  host callgrind counts, Cortex-M4/M7 counts under QEMU, SITL speed,
#                                 real-time serve loop (steps 2-5)
#   bench/run.sh --full           the same plus the criterion wall-clock benchmarks (a few minutes)
#   bench/run.sh --only serve     only the listed steps, comma separated, by number or name:
#                                 1 criterion, 2 callgrind, 3 qemu, 4 sitl, 5 serve; the figures of
#                                 the steps not run are kept from bench/results/results.json
#   bench/run.sh --check          the instruction-count regression check of tests/run.sh: callgrind
#                                 counts against bench/baseline/host-icount.json (+10 % fails)
#   bench/run.sh --update-baseline  rewrite that baseline from the current counts
#   bench/run.sh --gate           the deterministic M4 gate of tests/run.sh: the N = 50 Cortex-M4F
#                                 flight image under QEMU (and the micro image's self-checks: the
#                                 FPU square root, signing); fails if any configuration's worst
#                                 flight-core step exceeds 126,000 instructions (7.5 % of the 10 ms period) or
#                                 its worst whole autopilot tick (BoardLoop::tick with the MAVLink
#                                 autopilot, bench/m4/src/tick.rs) exceeds 200,000
#
# Step 5 serves the vehicle in real time for BENCH_SERVE_S seconds (default 60) and 60 simulated
# seconds at --speed 10; the issue's serve target is stated over 10 minutes, which
# `BENCH_SERVE_S=600 bench/run.sh --only serve` measures. It needs UDP ports 18579 and 14589
# (--instance 9) free.
#
# BENCH_CRITERION_FILTER=REGEX limits step 1 to the flight-core criterion cases that match (e.g.
# `BENCH_CRITERION_FILTER=mavlink bench/run.sh --only 1`); their medians replace those in
# results.json and every other median is kept.
#
# Writes bench/results/results.json and results.md, prints the table, and refreshes the
# "Loop timing" section of README.md. Raw outputs go to target/bench/. On a fresh machine it
# installs what it needs: the thumbv7em target (rustup), qemu-system-arm and valgrind (apt-get).
set -euo pipefail
cd "$(dirname "$0")/.."

MCU_TARGET=thumbv7em-none-eabihf
RAW=target/bench
RESULTS=bench/results
BASELINE=bench/baseline/host-icount.json
# A count may grow by this much over the baseline before --check fails [%].
MARGIN_PCT=10
# --gate: the worst M4 flight-core step allowed, any configuration, N = 50 [instructions].
GATE_WORST=126000
# --gate: the worst whole autopilot tick allowed, any configuration, N = 50 [instructions].
GATE_TICK_WORST=200000
# The bench/m4 project's own target directory, absolute: an exported CARGO_TARGET_DIR would
# otherwise move the images away from where this script looks for them.
M4_TARGET_DIR=$PWD/bench/m4/target
# QEMU: one instruction = 2^7 ns of virtual time, so the 25 MHz timer ticks 3.2 times per
# instruction and counts are exact (see bench/m4/src/main.rs).
QEMU_ICOUNT="shift=7,align=off,sleep=off"
# SITL runs are timed by the wall clock: each is repeated and the best kept (noise only slows).
SITL_REPEATS=9
BUDGETS=(16 32 50 100)
# Serve loop: simulated seconds of the real-time run (the issue's target is stated over 600 s),
# and of the run at --speed 10 (a 1 ms tick period).
SERVE_S=${BENCH_SERVE_S:-60}
SERVE_FAST_S=60
SERVE_INSTANCE=9
# Step 1 with a filter: only the matching cases of firmware/benches/core.rs and
# mavlink/benches/mavlink.rs (criterion regex).
CRIT_FILTER=${BENCH_CRITERION_FILTER:-}

FULL=0
CHECK=0
UPDATE_BASELINE=0
GATE=0
ONLY=""
while [ $# -gt 0 ]; do
  arg=$1
  shift
  case "$arg" in
    --full) FULL=1 ;;
    --check) CHECK=1 ;;
    --update-baseline) UPDATE_BASELINE=1 ;;
    --gate) GATE=1 ;;
    --only)
      [ $# -gt 0 ] || {
        echo "bench/run.sh: --only needs a list of steps (try --help)" >&2
        exit 2
      }
      ONLY=$1
      shift
      ;;
    --only=*) ONLY=${arg#--only=} ;;
    -h | --help)
      sed -n '2,30p' "$0"
      exit 0
      ;;
    *)
      echo "bench/run.sh: unknown option $arg (try --help)" >&2
      exit 2
      ;;
  esac
done

# The steps to run: 2-5 by default, 1 too with --full, or exactly those of --only.
STEPS=" 2 3 4 5 "
if [ -n "$ONLY" ]; then
  STEPS=" "
  for s in ${ONLY//,/ }; do
    case "$s" in
      1 | criterion) STEPS+="1 " ;;
      2 | callgrind) STEPS+="2 " ;;
      3 | qemu) STEPS+="3 " ;;
      4 | sitl) STEPS+="4 " ;;
      5 | serve) STEPS+="5 " ;;
      *)
        echo "bench/run.sh: --only: unknown step $s (1 criterion, 2 callgrind, 3 qemu, 4 sitl, 5 serve)" >&2
        exit 2
        ;;
    esac
  done
fi
[ "$FULL" = 1 ] && STEPS+="1 "
runs() { [[ "$STEPS" == *" $1 "* ]]; }

step() { printf '\n==> %s\n' "$*"; }

apt_install() {
  # Fresh CI machines: install Debian's package once, quietly.
  if [ -z "${APT_UPDATED:-}" ]; then
    apt-get update -qq
    APT_UPDATED=1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

need_valgrind() {
  command -v valgrind >/dev/null || apt_install valgrind
}

need_qemu() {
  command -v qemu-system-arm >/dev/null || apt_install qemu-system-arm
  if ! rustup target list --installed | grep -qx "$MCU_TARGET"; then
    rustup target add "$MCU_TARGET"
  fi
}

# Path of a bench executable, built with the bench profile (as `cargo bench` runs it).
bench_exe() {
  local pkg=$1 bench=$2 exe
  cargo bench --locked --quiet -p "$pkg" --bench "$bench" --no-run >&2
  exe=$(cargo bench --locked --quiet -p "$pkg" --bench "$bench" --no-run --message-format=json |
    python3 -c 'import json,sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == sys.argv[1]:
        print(m["executable"])' "$bench")
  if [ -z "$exe" ]; then
    echo "bench/run.sh: no executable for the $bench bench of $pkg" >&2
    exit 1
  fi
  echo "$exe"
}

# Instructions (callgrind Ir) of one case: callgrind counts inside plumb_icount_region only. The
# case's own line (calls, and what one call processes, e.g. bytes) with "ir" added.
callgrind_case() {
  local exe=$1 case=$2 log out ir
  log=$(mktemp)
  out=$(valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*plumb_icount_region*' \
    --callgrind-out-file=/dev/null --log-file="$log" "$exe" "$case")
  ir=$(sed -n 's/.*Collected : \([0-9]*\).*/\1/p' "$log")
  rm -f "$log"
  python3 -c 'import json,sys
d = json.loads(sys.argv[1])
d["ir"] = int(sys.argv[2])
print(json.dumps(d))' "$out" "$ir"
}

host_icount() {
  local out=$1 subset=${2:-all} exe case
  need_valgrind
  : >"$out"
  # The flight core's cases, then the MAVLink endpoint's (mavlink_*, plumb-mavlink's own bench).
  for pkg in plumb-firmware plumb-mavlink; do
    exe=$(bench_exe "$pkg" icount)
    for case in $("$exe" list); do
      callgrind_case "$exe" "$case" >>"$out"
    done
  done
  if [ "$subset" = all ]; then
    exe=$(bench_exe plumb-sitl plant_icount)
    callgrind_case "$exe" plant/rk4_step >>"$out"
  fi
}

qemu() {
  local machine=$1 elf=$2
  timeout 1800 qemu-system-arm -machine "$machine" -display none -monitor none -serial none \
    -semihosting-config enable=on,target=native -icount "$QEMU_ICOUNT" -kernel "$elf"
}

m4_build() {
  # $1: cpu (m4|m7), $2: cargo features ("" for N = 50); prints the image's path
  local cpu=$1 features=$2 dir=bench/m4 remap d
  # Source paths in the image (the panic locations' file names) without the checkout's and the
  # registry's directories, as a reproducible firmware build has them: the image's flash does
  # not then depend on where the repository or ~/.cargo is (issue 10: ~0.2 KB of .rodata here).
  # --config appends to the rustflags of bench/m4/.cargo/config.toml (RUSTFLAGS would replace them).
  remap="\"--remap-path-prefix=$PWD/=\""
  for d in "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/; do
    [ -d "$d" ] && remap+=", \"--remap-path-prefix=$d=\""
  done
  if [ "$cpu" = m7 ]; then
    (cd "$dir" && cargo build --config "target.$MCU_TARGET.rustflags = [\"-C\", \"target-cpu=cortex-m7\", $remap]" \
      --locked --release --quiet --target-dir "$M4_TARGET_DIR/m7" ${features:+--features "$features"})
    echo "$M4_TARGET_DIR/m7/$MCU_TARGET/release/plumb-bench-m4"
  else
    (cd "$dir" && cargo build --config "target.$MCU_TARGET.rustflags = [$remap]" \
      --locked --release --quiet --target-dir "$M4_TARGET_DIR" ${features:+--features "$features"})
    echo "$M4_TARGET_DIR/$MCU_TARGET/release/plumb-bench-m4"
  fi
}

if [ "$GATE" = 1 ]; then
  mkdir -p "$RAW/m4"
  step "M4 gate: worst flight-core step and whole tick of every configuration, N = 50, Cortex-M4F (QEMU -icount)"
  need_qemu
  elf=$(m4_build m4 "")
  qemu mps2-an386 "$elf" >"$RAW/m4/gate-m4-n50.jsonl"
  grep -q '"kind":"end"' "$RAW/m4/gate-m4-n50.jsonl" || {
    echo "bench/run.sh: the M4 gate image did not finish" >&2
    exit 1
  }
  # The micro image's self-checks (the FPU square root against libm's, the signing verdicts).
  elf=$(m4_build m4 micro)
  qemu mps2-an386 "$elf" >"$RAW/m4/gate-m4-n50-micro.jsonl"
  grep -q '"kind":"end"' "$RAW/m4/gate-m4-n50-micro.jsonl" || {
    echo "bench/run.sh: the M4 gate's micro image did not finish" >&2
    exit 1
  }
  grep -v '"kind":"\(meta\|end\)"' "$RAW/m4/gate-m4-n50-micro.jsonl" >>"$RAW/m4/gate-m4-n50.jsonl"
  python3 bench/report.py gate "$RAW/m4/gate-m4-n50.jsonl" "$GATE_WORST" "$GATE_TICK_WORST"
  exit 0
fi

if [ "$CHECK" = 1 ] || [ "$UPDATE_BASELINE" = 1 ]; then
  mkdir -p "$RAW"
  need_valgrind || true
  if ! command -v valgrind >/dev/null; then
    echo "!!! SKIPPED: instruction-count check: valgrind is missing and apt-get could not install it !!!"
    exit 0
  fi
  step "callgrind instruction counts of the flight core (host)"
  host_icount "$RAW/host-icount-check.jsonl" firmware
  if [ "$UPDATE_BASELINE" = 1 ]; then
    python3 bench/report.py baseline "$RAW/host-icount-check.jsonl" "$BASELINE"
  else
    python3 bench/report.py check "$RAW/host-icount-check.jsonl" "$BASELINE" "$MARGIN_PCT"
  fi
  exit 0
fi

mkdir -p "$RAW/m4" "$RESULTS"

step "machine"
python3 bench/report.py machine >"$RAW/machine.json"
cat "$RAW/machine.json"

if runs 2; then
  step "2. host instruction counts (callgrind)"
  host_icount "$RAW/host-icount.jsonl"
  cat "$RAW/host-icount.jsonl"
fi

if runs 3; then
  step "3. Cortex-M4 / Cortex-M7 instruction counts (qemu-system-arm -icount)"
  need_qemu
  for cpu in m4 m7; do
    machine=mps2-an386
    [ "$cpu" = m7 ] && machine=mps2-an500
    for n in "${BUDGETS[@]}"; do
      features=""
      [ "$n" != 50 ] && features="budget-$n"
      elf=$(m4_build "$cpu" "$features")
      cp "$elf" "$RAW/m4/$cpu-n$n.elf"
      echo "--- $cpu ($machine), N = $n"
      qemu "$machine" "$RAW/m4/$cpu-n$n.elf" | tee "$RAW/m4/$cpu-n$n.jsonl" | grep -E '"kind":"(step|tick|panic)"' || true
      grep -q '"kind":"end"' "$RAW/m4/$cpu-n$n.jsonl" || {
        echo "bench/run.sh: the $cpu N = $n image did not finish" >&2
        exit 1
      }
      # The micro image (the SOGP alone, flops, signing, fence, the sqrt check): its lines join
      # the flight image's, its size as "size_micro".
      elf=$(m4_build "$cpu" "${features:+$features,}micro")
      cp "$elf" "$RAW/m4/$cpu-n$n-micro.elf"
      qemu "$machine" "$RAW/m4/$cpu-n$n-micro.elf" | tee "$RAW/m4/$cpu-n$n-micro.jsonl" | grep -E '"kind":"(sogp|panic)"' || true
      grep -q '"kind":"end"' "$RAW/m4/$cpu-n$n-micro.jsonl" || {
        echo "bench/run.sh: the $cpu N = $n micro image did not finish" >&2
        exit 1
      }
      grep -v '"kind":"\(meta\|end\)"' "$RAW/m4/$cpu-n$n-micro.jsonl" >>"$RAW/m4/$cpu-n$n.jsonl"
    done
  done
  echo "--- instruction profile (PC sampling), Cortex-M4, N = 50"
  elf=$(m4_build m4 profile)
  cp "$elf" "$RAW/m4/m4-n50-profile.elf"
  qemu mps2-an386 "$RAW/m4/m4-n50-profile.elf" >"$RAW/m4/m4-n50-profile.jsonl"
  grep -q '"kind":"end"' "$RAW/m4/m4-n50-profile.jsonl"
  python3 bench/report.py profile "$RAW/m4/m4-n50-profile.elf" "$RAW/m4/m4-n50-profile.jsonl" >"$RAW/m4/profile.json"
  # The image's own code, by crate (the step's code is plumb_firmware + nalgebra + libm + soft float).
  python3 bench/report.py symbols "$RAW/m4/m4-n50.elf" >"$RAW/m4/symbols.json"
fi

if runs 4; then
  step "4. SITL speed: headless plumb-sitl run, real-time factor"
  cargo build --locked --release --quiet -p plumb-sitl
  SITL=target/release/plumb-sitl
  : >"$RAW/sitl.jsonl"
  scenarios=$("$SITL" list | awk '/^scenarios:/{s=1; next} /^controllers:/{s=0} s{print $1}')
  controllers=$("$SITL" list | awk '/^controllers:/{s=1; next} s{print $1}')
  # Repeats outermost: a burst of load from elsewhere then spoils one run of many cases, not all
  # runs of one case.
  for rep in $(seq "$SITL_REPEATS"); do
    for sc in $scenarios; do
      for c in $controllers; do
        "$SITL" run --scenario "$sc" --controller "$c" --json |
          python3 -c 'import json,sys
d = json.load(sys.stdin)
print(json.dumps({"scenario": d["scenario"], "controller": d["controller"], "rep": int(sys.argv[1]),
                  "sim_time_s": d["sim_time_s"], "realtime_factor": d["realtime_factor"]}))' "$rep" >>"$RAW/sitl.jsonl"
      done
    done
    echo "  pass $rep of $SITL_REPEATS done"
  done
fi

# One serve-mode run: $1 output JSON, $2 speed, $3 simulated seconds. The JSON is plumb-sitl's
# --stats line plus the run's parameters, wall time and load.
serve_run() {
  local out=$1 speed=$2 dur=$3 log port wall_max t0 t1 load0
  log=${out%.json}.log
  # Both links bind 0.0.0.0:(18570+i, 14580+i); something else holding one would make
  # plumb-sitl fail after its build, so say so first.
  for port in $((18570 + SERVE_INSTANCE)) $((14580 + SERVE_INSTANCE)); do
    if ! python3 -c 'import socket,sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("0.0.0.0", int(sys.argv[1])))' "$port" 2>/dev/null; then
      echo "bench/run.sh: UDP port $port is busy (another plumb-sitl --instance $SERVE_INSTANCE, or another" \
        "program, holds it): stop it and rerun step 5 (bench/run.sh --only serve)" >&2
      exit 1
    fi
  done
  # Wall time is dur/speed; allow two minutes more before calling it hung.
  wall_max=$(awk -v d="$dur" -v s="$speed" 'BEGIN{printf "%d", d / s + 120}')
  echo "--- --speed $speed, $dur s simulated (period $(awk -v s="$speed" 'BEGIN{print 10 / s}') ms," \
    "about $(awk -v d="$dur" -v s="$speed" 'BEGIN{print d / s}') s of wall time)"
  load0=$(cut -d' ' -f1 /proc/loadavg)
  t0=$(date +%s.%N)
  if ! timeout "$wall_max" "$SITL" --instance "$SERVE_INSTANCE" --speed "$speed" --duration "$dur" --stats \
    >"$log" 2>&1; then
    cat "$log" >&2
    if grep -q "cannot bind" "$log"; then
      echo "bench/run.sh: plumb-sitl could not bind its UDP ports (--instance $SERVE_INSTANCE:" \
        "$((18570 + SERVE_INSTANCE)), $((14580 + SERVE_INSTANCE))): a port is busy; free it and rerun" >&2
    else
      echo "bench/run.sh: the serve run at --speed $speed failed or did not stop within $wall_max s" >&2
    fi
    exit 1
  fi
  t1=$(date +%s.%N)
  grep '^plumb-sitl: stopped' "$log" || true
  python3 -c 'import json,sys
out, speed, dur, t0, t1, load0, log = sys.argv[1:]
lines = [l for l in open(log) if l.startswith("{") and "\"timing\"" in l]
if not lines:
    sys.exit("bench/run.sh: no --stats line in " + log)
d = json.loads(lines[-1])
d = {"speed": float(speed), "duration_s": float(dur), "period_ms": 10.0 / float(speed),
     "wall_s": round(float(t1) - float(t0), 2), "load_average_1_start": float(load0),
     "load_average_1_end": float(open("/proc/loadavg").read().split()[0]), **d}
with open(out, "w") as f:
    f.write(json.dumps(d) + "\n")
print(json.dumps(d))' "$out" "$speed" "$dur" "$t0" "$t1" "$load0" "$log"
}

if runs 5; then
  step "5. real-time serve loop: plumb-sitl serve mode, tick lateness against the deadlines"
  if ! [[ "$SERVE_S" =~ ^[0-9]+([.][0-9]+)?$ ]] || [ "$(awk -v s="$SERVE_S" 'BEGIN{print (s > 0)}')" != 1 ]; then
    echo "bench/run.sh: BENCH_SERVE_S=$SERVE_S: must be a positive number of seconds" >&2
    exit 2
  fi
  cargo build --locked --release --quiet -p plumb-sitl
  SITL=target/release/plumb-sitl
  rm -f "$RAW/serve.json" "$RAW/serve-speed10.json"
  # Real time (10 ms ticks): the issue's target (p99 lateness < 1 ms, 0 missed deadlines) is
  # stated over 600 s; BENCH_SERVE_S=600 measures that.
  serve_run "$RAW/serve.json" 1 "$SERVE_S"
  # Ten times real time: 1 ms ticks, the same work per tick.
  serve_run "$RAW/serve-speed10.json" 10 "$SERVE_FAST_S"
fi

if runs 1 && [ -n "$CRIT_FILTER" ]; then
  step "1. host wall clock (criterion), only the flight-core cases matching $CRIT_FILTER"
  cargo bench --locked -p plumb-firmware --bench core -- "$CRIT_FILTER"
  cargo bench --locked -p plumb-mavlink --bench mavlink -- "$CRIT_FILTER"
elif runs 1; then
  step "1. host wall clock (criterion)"
  rm -rf target/criterion
  cargo bench --locked -p plumb-firmware --bench core
  cargo bench --locked -p plumb-mavlink --bench mavlink
  cargo bench --locked -p plumb-sitl --bench plant
else
  step "1. host wall clock (criterion): not run (bench/run.sh --full); the last --full figures are kept"
fi

step "results"
CRIT=0
runs 1 && CRIT=1
python3 bench/report.py assemble "$RAW" "$RESULTS" README.md "$CRIT" "$(echo $STEPS | tr ' ' ',')" "$CRIT_FILTER"
