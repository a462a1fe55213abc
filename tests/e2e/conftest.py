"""Fixtures for the end-to-end tests: the real `plumb-sitl` binary on its own instance number.

Every test starts its own vehicle (instance i: API link bound to 14580+i, sending to 14540+i;
system id i+1), so tests can run in any order, and stops it by its process id. The simulator
runs faster than real time (``--speed``) so the suite stays short; timeouts below only guard
against a hang, no test asserts on wall-clock timing.
"""

import itertools
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("PLUMB_SITL", ROOT / "target" / "release" / "plumb-sitl"))
SPEED = float(os.environ.get("PLUMB_E2E_SPEED", "4"))

# Instance numbers 1..9 (PX4 caps the API port at 14549); 0 is left for a user's own session.
# Reused in turn: each test's vehicles are stopped (their ports freed) before the next test.
# PLUMB_E2E_INSTANCES="LO-HI" narrows the range, so two suites on one machine do not share ports.


def _instance_range() -> range:
    spec = os.environ.get("PLUMB_E2E_INSTANCES", "1-9")
    lo, _, hi = spec.partition("-")
    lo_i, hi_i = int(lo), int(hi or lo)
    if not 1 <= lo_i <= hi_i <= 9:
        raise ValueError(f"PLUMB_E2E_INSTANCES={spec!r}: want LO-HI within 1-9")
    return range(lo_i, hi_i + 1)


_instances = itertools.cycle(_instance_range())


class Vehicle:
    """One running plumb-sitl process."""

    def __init__(self, instance: int, extra: list[str]):
        self.instance = instance
        self.sysid = instance + 1
        self.api_port = 14540 + instance
        self.speed = SPEED
        args = [str(BINARY), "--instance", str(instance), "--speed", str(SPEED), *extra]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def stop(self) -> str:
        """Ctrl-C the process (it stops cleanly), kill it if it does not; return its output."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        out = self.proc.stdout.read() if self.proc.stdout else ""
        return out

    def sim_seconds(self, wall_s: float) -> float:
        return wall_s * self.speed

    def wall_seconds(self, sim_s: float) -> float:
        return sim_s / self.speed


@pytest.fixture
def vehicle_factory():
    started: list[Vehicle] = []

    def start(*extra: str) -> Vehicle:
        assert BINARY.exists(), f"build first: cargo build --release -p plumb-sitl ({BINARY})"
        v = Vehicle(next(_instances), list(extra))
        started.append(v)
        return v

    yield start
    for v in started:
        out = v.stop()
        if v.proc.returncode not in (0, -signal.SIGINT):
            print(out)


def wait_for(pred, timeout_s: float, what: str, poll_s: float = 0.02):
    """Poll `pred` until it returns a truthy value; fail the test after `timeout_s` (a hang guard)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(poll_s)
    pytest.fail(f"timed out waiting for {what}")
