#!/usr/bin/env bash
# Passes every test of the project on a fresh machine: installs what it needs, builds, runs the
# Rust tests, lints, and cross-builds the flight core for the Cortex-M4F.
set -euo pipefail
cd "$(dirname "$0")/.."

MCU_TARGET=thumbv7em-none-eabihf

step() { printf '\n==> %s\n' "$*"; }

step "toolchain"
if ! rustup target list --installed | grep -qx "$MCU_TARGET"; then
  rustup target add "$MCU_TARGET"
fi
rustup component list --installed | grep -q '^clippy' || rustup component add clippy
rustup component list --installed | grep -q '^rustfmt' || rustup component add rustfmt

step "format"
cargo fmt --all -- --check

step "lint"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet

step "Rust tests"
PROPTEST_CASES="${PROPTEST_CASES:-1000}" cargo test --workspace --locked

step "fuzz: 10^6 frames through the reader, endpoint and autopilot (fixed seed; mavlink/tests/fuzz.rs)"
# The long run for the note: PLUMB_FUZZ_FRAMES=100000000 (same command).
PLUMB_FUZZ_FRAMES=1000000 cargo test --locked --release -p plumb-mavlink --test fuzz -- --nocapture

step "cross-build for $MCU_TARGET (no_std)"
cargo build --locked --release --target "$MCU_TARGET" -p plumb-firmware -p plumb-hal -p plumb-mavlink

step "end-to-end: pymavlink and MAVSDK against the real plumb-sitl"
cargo build --locked --release -p plumb-sitl
VENV=tests/.venv
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt
# Ray for tests/e2e/test_ray.py (about 60 s and 580 MB on a fresh venv; tools/ray/requirements.txt).
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r tools/ray/requirements.txt
(cd tests/e2e && PLUMB_SITL="$PWD/../../target/release/plumb-sitl" ../.venv/bin/python -m pytest -q -p no:cacheprovider)

step "instruction-count regression check (callgrind; fails past +10 % of bench/baseline/host-icount.json)"
# Counts, not seconds: the same binary gives the same count on a loaded machine. Installs valgrind
# if it is missing; if it cannot, the check says so loudly and is skipped.
bench/run.sh --check

step "Cortex-M4F loop-timing gate (QEMU -icount; fails if any configuration's worst flight-core step, N = 50, exceeds 126,000 instructions or its worst whole autopilot tick 200,000)"
# Deterministic: QEMU counts instructions, not time, so a loaded machine cannot fool it. Installs
# qemu-system-arm and the thumbv7em target if they are missing.
bench/run.sh --gate

step "all tests passed"
