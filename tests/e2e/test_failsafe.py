"""Failsafes against the real plumb-sitl binary (issue 11, item 5): datalink loss (NAV_DLL_ACT,
COM_DL_LOSS_T), the simulated battery and the low-battery failsafe (BAT_LOW_THR, BAT_CRIT_THR,
COM_LOW_BAT_ACT), and offboard setpoints below the ground.

Latencies are measured in the vehicle's own simulated time (`time_boot_ms` of its ATTITUDE,
LOCAL_POSITION_NED and GLOBAL_POSITION_INT streams), never on the wall clock.
"""

import math
import struct
import time

from pyulog import ULog

from conftest import wait_for
from test_pymavlink import ALT_TOL_M, PX4_MAIN_AUTO, PX4_SUB_LAND, PX4_SUB_LOITER, TAKEOFF_ALT_M, M, Link, \
    arm_and_take_off, px4_mode, upload_mission

PX4_SUB_RTL = 5
PX4_MAIN_OFFBOARD = 6
COM_DL_LOSS_T_S = 10.0  # PX4's default
# Acting within COM_DL_LOSS_T + 0.5 s (issue 11); the bound below adds the stream period (0.1 s)
# by which the last time stamp seen before the mode change can lag the change.
DLL_MARGIN_S = 0.5
STAMPED = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")


class Gcs(Link):
    """A ground station that heartbeats (MAV_TYPE_GCS) once per simulated second while `beating`,
    and remembers the vehicle's latest time stamp."""

    def __init__(self, v):
        self.beating = True
        self.boot_ms = None
        self.last_beat_wall = 0.0
        self.last_beat_boot_ms = None
        self.texts = []
        self.consumed = []  # (boot_ms, mAh) from BATTERY_STATUS
        super().__init__(v)

    def _tick(self):
        if self.beating and time.monotonic() - self.last_beat_wall >= self.v.wall_seconds(1.0):
            self.heartbeat()
            self.last_beat_wall = time.monotonic()
            self.last_beat_boot_ms = self.boot_ms

    def _seen(self, msg):
        if msg.get_srcSystem() != self.v.sysid:
            return
        if msg.get_type() in STAMPED:
            self.boot_ms = msg.time_boot_ms
        elif msg.get_type() == "STATUSTEXT":
            self.texts.append((self.boot_ms, msg.severity, msg.text))
        elif msg.get_type() == "BATTERY_STATUS" and self.boot_ms is not None:
            self.consumed.append((self.boot_ms, msg.current_consumed))

    def remaining_at(self, boot_ms, capacity_mah, start):
        """The remaining fraction at `boot_ms`, from the charge used (BATTERY_STATUS at 1 Hz,
        interpolated), or None outside the samples."""
        for (t0, c0), (t1, c1) in zip(self.consumed, self.consumed[1:]):
            if t0 <= boot_ms <= t1 and t1 > t0:
                used = c0 + (c1 - c0) * (boot_ms - t0) / (t1 - t0)
                return start - used / capacity_mah
        return None

    def recv(self, kind, timeout_s=10.0, cond=None):
        kinds = [kind] if isinstance(kind, str) else list(kind)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._tick()
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            self._seen(msg)
            if msg.get_srcSystem() != self.v.sysid or msg.get_type() not in kinds:
                continue
            if cond is None or cond(msg):
                return msg
        return None

    def pump(self, wall_s):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self._tick()
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                self._seen(msg)

    def set_param(self, name, value):
        """Set an INT32 parameter (PX4's bytewise encoding, as AUTOPILOT_VERSION declares)."""
        as_float = struct.unpack("<f", struct.pack("<i", value))[0]
        self.m.mav.param_set_send(self.v.sysid, 1, name.encode(), as_float, M.MAV_PARAM_TYPE_INT32)
        pv = self.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == name)
        got = struct.unpack("<i", struct.pack("<f", pv.param_value))[0] if pv else None
        assert got == value, f"{name} = {value} not taken ({got})"

    def text(self, pred, timeout_s):
        """The first STATUSTEXT (since the start) whose text satisfies `pred`: (boot_ms, severity, text)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for t in self.texts:
                if pred(t[2]):
                    return t
            self.pump(0.05)
        return None


def mode_change_latency(gcs, main, sub, timeout_sim_s):
    """Stop heartbeating; wait for HEARTBEAT to show `main`/`sub`. Return (lower, upper) bounds of
    the simulated time from the vehicle's receipt of the last heartbeat to the mode change [s]."""
    gcs.pump(gcs.v.wall_seconds(1.2))  # a heartbeat has just gone out, with a time stamp before it
    gcs.beating = False
    last_beat_ms = gcs.last_beat_boot_ms
    assert last_beat_ms is not None
    hb = gcs.recv("HEARTBEAT", gcs.v.wall_seconds(timeout_sim_s), cond=lambda h: px4_mode(h.custom_mode) == (main, sub))
    assert hb is not None, f"no switch to {main}/{sub} within {timeout_sim_s} s after the last heartbeat"
    before_ms = gcs.boot_ms
    after = gcs.recv(list(STAMPED), 5)
    assert after is not None
    return (before_ms - last_beat_ms) / 1e3, (after.time_boot_ms - last_beat_ms) / 1e3, hb


def test_datalink_loss_in_hold_returns_within_com_dl_loss_t_and_regaining_it_does_not_undo_it(vehicle_factory):
    gcs = Gcs(vehicle_factory())
    arm_and_take_off(gcs)
    lo, hi, hb = mode_change_latency(gcs, PX4_MAIN_AUTO, PX4_SUB_RTL, COM_DL_LOSS_T_S + 5)
    print(f"DLL action (RTL) {lo:.2f}..{hi:.2f} s after the last GCS heartbeat (COM_DL_LOSS_T {COM_DL_LOSS_T_S} s)")
    assert COM_DL_LOSS_T_S - 0.2 <= hi and lo <= COM_DL_LOSS_T_S + DLL_MARGIN_S, (lo, hi)
    assert hi <= COM_DL_LOSS_T_S + DLL_MARGIN_S + 0.1, (lo, hi)
    # HEARTBEAT says a failsafe is in force, as PX4 (MAV_STATE_CRITICAL while armed in failsafe).
    assert hb.system_status == M.MAV_STATE_CRITICAL, hb.system_status
    t = gcs.text(lambda s: "link lost" in s.lower(), 5)
    assert t is not None and t[1] <= M.MAV_SEVERITY_CRITICAL, gcs.texts
    # The link comes back: it is said, and the vehicle keeps returning (PX4 does not undo the action).
    gcs.beating = True
    t = gcs.text(lambda s: "data link regained" in s.lower(), gcs.v.wall_seconds(4))
    assert t is not None, gcs.texts
    gcs.pump(gcs.v.wall_seconds(2))
    hb = gcs.recv("HEARTBEAT", 5)
    assert px4_mode(hb.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_RTL)
    # The operator takes over: Hold, and the failsafe state ends.
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_AUTO, PX4_SUB_LOITER) == M.MAV_RESULT_ACCEPTED
    hb = gcs.recv("HEARTBEAT", 5, cond=lambda h: px4_mode(h.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_LOITER))
    assert hb is not None and hb.system_status == M.MAV_STATE_ACTIVE


def test_datalink_loss_in_a_mission_lands_with_nav_dll_act_land_and_not_at_all_when_disabled(vehicle_factory):
    gcs = Gcs(vehicle_factory())
    home = gcs.recv("HOME_POSITION", 20)
    lat0, lon0 = home.latitude, home.longitude

    def item(seq, cmd, dn_m, alt_m):
        dlat = int(dn_m / 6378137.0 * 180 / math.pi * 1e7)
        return M.MAVLink_mission_item_int_message(
            gcs.v.sysid, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
            0, 0.5, 0, float("nan"), lat0 + dlat, lon0, alt_m, M.MAV_MISSION_TYPE_MISSION)

    items = [item(0, M.MAV_CMD_NAV_TAKEOFF, 0, 5.0), item(1, M.MAV_CMD_NAV_WAYPOINT, 80.0, 5.0),
             item(2, M.MAV_CMD_NAV_WAYPOINT, 0.0, 5.0)]
    assert upload_mission(gcs, items)[0] == M.MAV_MISSION_ACCEPTED
    gcs.set_param("NAV_DLL_ACT", 3)  # Land
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_MISSION_START, 0, len(items) - 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("MISSION_ITEM_REACHED", gcs.v.wall_seconds(30), cond=lambda r: r.seq == 0) is not None
    lo, hi, _ = mode_change_latency(gcs, PX4_MAIN_AUTO, PX4_SUB_LAND, COM_DL_LOSS_T_S + 5)
    print(f"DLL action (Land, in Mission) {lo:.2f}..{hi:.2f} s after the last GCS heartbeat")
    assert lo <= COM_DL_LOSS_T_S + DLL_MARGIN_S and hi <= COM_DL_LOSS_T_S + DLL_MARGIN_S + 0.1, (lo, hi)
    assert COM_DL_LOSS_T_S - 0.2 <= hi, (lo, hi)

    # Disabled (0): the same loss changes nothing.
    gcs.beating = True
    gcs.pump(gcs.v.wall_seconds(1.5))
    gcs.set_param("NAV_DLL_ACT", 0)
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_AUTO, PX4_SUB_LOITER) == M.MAV_RESULT_ACCEPTED
    gcs.pump(gcs.v.wall_seconds(1.5))
    gcs.beating = False
    changed = gcs.recv("HEARTBEAT", gcs.v.wall_seconds(COM_DL_LOSS_T_S + 3),
                       cond=lambda h: px4_mode(h.custom_mode) != (PX4_MAIN_AUTO, PX4_SUB_LOITER))
    assert changed is None, f"mode changed to {px4_mode(changed.custom_mode)} with NAV_DLL_ACT 0"


def test_nearly_empty_battery_warns_at_bat_low_thr_and_returns_at_bat_crit_thr(vehicle_factory, tmp_path):
    # A 5 Ah pack started at 17 %: hover draws about 80 A, so 1 % lasts about 2.3 simulated seconds.
    gcs = Gcs(vehicle_factory("--battery-mah", "5000", "--battery-start", "17", "--log", str(tmp_path)))
    st = gcs.recv("BATTERY_STATUS", 10)
    assert st is not None and 16 <= st.battery_remaining <= 17, st
    # The 12S pack at 17 % rests near 12 x 3.72 V.
    assert 43.0 < st.voltages[0] / 1000 < 46.0, st.voltages[0]
    arm_and_take_off(gcs)
    # Under hover load the voltage sags below the resting voltage, and the current is reported.
    loaded = gcs.recv("BATTERY_STATUS", 5)
    assert loaded.current_battery > 3000 and loaded.voltages[0] < st.voltages[0], loaded

    remaining = []  # (boot_ms, percent) from SYS_STATUS

    def watch(until, timeout_sim_s):
        end = time.monotonic() + gcs.v.wall_seconds(timeout_sim_s)
        while time.monotonic() < end:
            msg = gcs.recv(["SYS_STATUS", "HEARTBEAT", "STATUSTEXT"], 1)
            if msg is None:
                continue
            if msg.get_type() == "SYS_STATUS":
                remaining.append((gcs.boot_ms, msg.battery_remaining, msg))
            if until(msg):
                return msg
        return None

    low = watch(lambda m: m.get_type() == "STATUSTEXT" and "low battery" in m.text.lower(), 60)
    assert low is not None, f"no low-battery warning; texts {gcs.texts}, remaining {[r[1] for r in remaining]}"
    assert low.severity == M.MAV_SEVERITY_WARNING
    before = [r for r in remaining][-1][1]
    t_low = gcs.boot_ms
    assert 14 <= before <= 15, before  # BAT_LOW_THR 0.15
    hb = gcs.recv("HEARTBEAT", 3)
    frac_low = gcs.remaining_at(t_low, 5000, 0.17)
    print(f"low-battery warning at remaining {frac_low:.4f} (SYS_STATUS last at {before} %)")
    assert frac_low is not None and abs(frac_low - 0.15) < 0.003, frac_low
    assert px4_mode(hb.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_LOITER), "a warning must not change the mode"

    rtl = watch(lambda m: m.get_type() == "HEARTBEAT" and px4_mode(m.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_RTL), 60)
    assert rtl is not None, f"no RTL at critical; texts {gcs.texts}"
    at = remaining[-1][1]
    t_crit = gcs.boot_ms
    assert 6 <= at <= 7, at  # BAT_CRIT_THR 0.07
    gcs.recv("BATTERY_STATUS", 3)
    frac_crit = gcs.remaining_at(t_crit, 5000, 0.17)
    print(f"critical-battery action (RTL) at remaining {frac_crit:.4f} (SYS_STATUS last at {at} %)")
    assert frac_crit is not None and abs(frac_crit - 0.07) < 0.003, frac_crit
    assert rtl.system_status == M.MAV_STATE_CRITICAL
    t = gcs.text(lambda s: "critical battery" in s.lower(), 5)
    assert t is not None and t[1] == M.MAV_SEVERITY_CRITICAL, gcs.texts
    # SYS_STATUS: the battery is no longer healthy (present and enabled still).
    st = gcs.recv("SYS_STATUS", 5)
    bit = M.MAV_SYS_STATUS_SENSOR_BATTERY
    assert st.onboard_control_sensors_present & bit and not st.onboard_control_sensors_health & bit

    # The ULog's battery_status (PX4's topic) shows the pack draining and the levels rising.
    gcs.v.stop()
    (ulg,) = tmp_path.glob("*.ulg")
    bs = ULog(str(ulg), ["battery_status"]).get_dataset("battery_status").data
    rem, warn, volt = bs["remaining"], bs["warning"], bs["voltage_v"]
    assert all(b <= a + 1e-6 for a, b in zip(rem, rem[1:])), "remaining rose"
    assert rem[-1] < 0.07 < 0.15 < rem[0] <= 0.17
    assert set(warn) >= {0, 1, 2} and all(b >= a for a, b in zip(warn, warn[1:]))
    first_low = next(i for i, w in enumerate(warn) if w >= 1)
    assert rem[first_low] < 0.15 <= rem[first_low - 1]
    assert max(volt) < 46.0 and min(volt) > 40.0


def test_battery_options_are_validated_before_anything_prints(vehicle_factory):
    for args in (["--battery-start", "120"], ["--battery-start", "-1"], ["--battery-mah", "0"],
                 ["--battery-mah", "nan"]):
        v = vehicle_factory(*args)
        v.proc.wait(timeout=10)
        out = v.proc.stdout.read()
        assert v.proc.returncode != 0, args
        assert out.strip().count("\n") == 0 and "--battery" in out, out


def test_offboard_position_below_the_ground_is_refused(vehicle_factory):
    # Issue 11.5: an offboard setpoint 1e6 m down drove the vehicle into the ground.
    gcs = Gcs(vehicle_factory())
    arm_and_take_off(gcs)
    pos_only = 0x0DF8

    def stream(z, wall_s):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            gcs.m.mav.set_position_target_local_ned_send(
                0, gcs.v.sysid, 1, M.MAV_FRAME_LOCAL_NED, pos_only, 0, 0, z, 0, 0, 0, 0, 0, 0, 0, 0)
            gcs.pump(0.02)

    # Refused: OFFBOARD cannot be entered on such setpoints.
    stream(1e6, 0.5)
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0) != M.MAV_RESULT_ACCEPTED
    # In OFFBOARD on good setpoints, bad ones are dropped: the vehicle stays up.
    stream(-TAKEOFF_ALT_M, 0.5)
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0) == M.MAV_RESULT_ACCEPTED
    for z in (1e6, 5.0, 0.5):
        stream(z, gcs.v.wall_seconds(3))
        alt = gcs.altitude_m()
        assert alt > TAKEOFF_ALT_M - ALT_TOL_M, f"setpoint {z} m down: descended to {alt:.2f} m"
        stream(-TAKEOFF_ALT_M, 0.5)
        gcs.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0)
    wait_for(lambda: gcs.altitude_m() > 1.0, 5, "still flying")
