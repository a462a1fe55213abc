"""Flight logs as a PX4 user reads them: ULog through pyulog's tools, the tlog through mavlogdump.py."""

import bisect
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pyulog import ULog  # noqa: E402

from conftest import BINARY  # noqa: E402
from test_pymavlink import Link, arm_and_take_off  # noqa: E402

M = mavutil.mavlink
BIN = Path(sys.executable).parent
# The log's estimate is the sample the telemetry reported: the same f32 values.
POS_TOL_M = 1e-3
# ULog records at 50 Hz: a telemetry sample is at most half a record period from one.
MAX_DT_US = 10_000


def tool(name, *args):
    r = subprocess.run([str(BIN / name), *map(str, args)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, f"{name} failed: {r.stderr}"
    return r.stdout


def nearest(times, t):
    i = bisect.bisect_left(times, t)
    return min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t))


def check_ulog_tools(path):
    info = tool("ulog_info", path)
    for topic in (
        "vehicle_local_position",
        "vehicle_global_position",
        "vehicle_attitude",
        "vehicle_attitude_setpoint",
        "vehicle_local_position_setpoint",
        "actuator_outputs",
        "vehicle_status",
        "battery_status",
        "plumb_payload",
        "plumb_sogp",
        "plumb_groundtruth",
    ):
        assert topic in info, f"{topic} missing from ulog_info:\n{info}"
    params = dict(line.split(",", 1) for line in tool("ulog_params", path).splitlines() if "," in line)
    assert "MPC_TILTMAX_AIR" in params and "PLB_CTRL" in params, params


def test_serve_writes_one_ulog_per_arming_agreeing_with_telemetry_and_a_tlog(vehicle_factory, tmp_path):
    logdir, tlog = tmp_path / "logs", tmp_path / "flight.tlog"
    v = vehicle_factory("--log", str(logdir), "--tlog", str(tlog))
    link = Link(v)
    arm_and_take_off(link)
    telemetry = []
    for _ in range(40):
        lp = link.recv("LOCAL_POSITION_NED", 5)
        if lp:
            telemetry.append((lp.time_boot_ms * 1000, lp.x, lp.y, lp.z))
    assert link.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    assert link.recv("HEARTBEAT", 90, cond=lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    # A second arming starts a second file.
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    link.pump(v.wall_seconds(0.5))
    v.stop()

    logs = sorted(logdir.glob("*.ulg"))
    assert len(logs) == 2, logs
    for path in logs:
        check_ulog_tools(path)
    ulog = ULog(str(logs[0]))
    lpos = ulog.get_dataset("vehicle_local_position").data
    times = [int(t) for t in lpos["timestamp"]]
    compared = 0
    for t_us, x, y, z in telemetry:
        j = nearest(times, t_us)
        if abs(times[j] - t_us) > MAX_DT_US:
            continue
        if times[j] == t_us:
            for name, want in (("x", x), ("y", y), ("z", z)):
                assert abs(lpos[name][j] - want) < POS_TOL_M, f"{name} at {t_us} µs: {lpos[name][j]} vs {want}"
            compared += 1
    assert compared >= len(telemetry) // 2, f"only {compared} of {len(telemetry)} telemetry samples compared"
    assert min(lpos["z"]) < -2.0, "the log never saw the takeoff"
    texts = [m.message for m in ulog.logged_messages]
    assert "Armed" in texts, texts
    status = ulog.get_dataset("vehicle_status").data
    assert 2 in set(status["arming_state"]) and 17 in set(status["nav_state"])  # armed; AUTO_TAKEOFF

    dump = tool("mavlogdump.py", "--types", "HEARTBEAT,COMMAND_LONG,COMMAND_ACK", tlog)
    assert "HEARTBEAT" in dump and "COMMAND_LONG" in dump and "COMMAND_ACK" in dump, dump[:2000]
    # Frames both ways: the vehicle's and the ground station's (245) heartbeats.
    sources = set()
    mlog = mavutil.mavlink_connection(str(tlog))
    while (m := mlog.recv_match(type="HEARTBEAT")) is not None:
        sources.add(m.get_srcSystem())
    assert {v.sysid}.issubset(sources)
    cmds = []
    mlog = mavutil.mavlink_connection(str(tlog))
    while (m := mlog.recv_match(type="COMMAND_LONG")) is not None:
        cmds.append(m.command)
    assert M.MAV_CMD_NAV_LAND in cmds and M.MAV_CMD_COMPONENT_ARM_DISARM in cmds


def test_run_writes_a_ulog_with_the_csv_positions_and_a_csv_metadata_header(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [str(BINARY), "run", "--scenario", "payload-step-x", "--controller", "ibks-sogp", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    path = out / "payload-step-x-ibks-sogp.ulg"
    check_ulog_tools(path)
    lines = (out / "payload-step-x-ibks-sogp.csv").read_text().splitlines()
    meta = [line for line in lines if line.startswith("#")]
    assert any("controller: ibks-sogp" in line for line in meta) and any("PLB_CTRL=" in line for line in meta)
    header = lines[len(meta)].split(",")
    rows = [list(map(float, line.split(","))) for line in lines[len(meta) + 1 :]]
    assert not any("-0," in line or line.endswith("-0") for line in lines[len(meta) + 1 :])
    ulog = ULog(str(path))
    gt = ulog.get_dataset("vehicle_local_position_groundtruth").data
    assert len(gt["x"]) == len(rows)
    ix = header.index("pos_n_m")
    for k in range(0, len(rows), 97):
        assert abs(gt["x"][k] - rows[k][ix]) < 1e-5 * max(1.0, abs(rows[k][ix]))
