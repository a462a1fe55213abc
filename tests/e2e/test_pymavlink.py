"""pymavlink against the real plumb-sitl binary over UDP (PX4's port layout)."""

import math
import os
import random
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from conftest import wait_for  # noqa: E402

M = mavutil.mavlink
# PX4 custom mode: main mode in bits 16..23, sub mode in bits 24..31.
PX4_MAIN_AUTO = 4
PX4_SUB_LOITER, PX4_SUB_TAKEOFF, PX4_SUB_LAND, PX4_SUB_MISSION = 3, 2, 6, 4
TAKEOFF_ALT_M = 2.5  # MIS_TAKEOFF_ALT default, as PX4
ALT_TOL_M = 0.3


def px4_mode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


class Link:
    """A pymavlink ground station on the vehicle's API port."""

    def __init__(self, v):
        self.v = v
        self.m = mavutil.mavlink_connection(f"udpin:0.0.0.0:{v.api_port}", source_system=245, source_component=190)
        self.hb = self.recv("HEARTBEAT", timeout_s=30)
        assert self.hb is not None, "no heartbeat"
        self.m.target_system = self.v.sysid
        self.m.target_component = 1

    def recv(self, kind, timeout_s=10.0, cond=None):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            msg = self.m.recv_match(type=kind, blocking=True, timeout=0.2)
            if msg is None or msg.get_srcSystem() != self.v.sysid:
                continue
            if cond is None or cond(msg):
                return msg
        return None

    def command(self, cmd, *params, timeout_s=5.0, attempts=3):
        """COMMAND_LONG as the command protocol sends it: resent (confirmation 1, 2) when no
        COMMAND_ACK comes within `timeout_s`, as QGC and MAVSDK do (a reply can be lost on a
        busy link: the vehicle drops what does not fit a tick's queue and counts it)."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(attempts):
            self.m.mav.command_long_send(self.v.sysid, 1, cmd, confirmation, *p)
            ack = self.recv("COMMAND_ACK", timeout_s, cond=lambda a: a.command == cmd)
            if ack is not None:
                return ack.result
        raise AssertionError(f"no COMMAND_ACK for {cmd} in {attempts} attempts")

    def pump(self, wall_s):
        """Keep reading for `wall_s` (sleeping instead would let the socket buffer overflow)."""
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.m.recv_match(blocking=True, timeout=0.05)

    def heartbeat(self):
        self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def altitude_m(self):
        lp = self.recv("LOCAL_POSITION_NED", 5)
        return -lp.z if lp else None

    def wait_mode(self, main, sub, timeout_s=30):
        hb = self.recv("HEARTBEAT", timeout_s, cond=lambda h: px4_mode(h.custom_mode) == (main, sub))
        assert hb is not None, f"mode never became {main}/{sub}"
        return hb


def arm_and_take_off(link):
    """Arm, take off to MIS_TAKEOFF_ALT and wait until Hold has settled there."""
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    nan = float("nan")
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan) == M.MAV_RESULT_ACCEPTED
    link.wait_mode(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF, timeout_s=10)
    link.wait_mode(PX4_MAIN_AUTO, PX4_SUB_LOITER, timeout_s=60)
    # AUTO.TAKEOFF hands over to Hold near the altitude; Hold settles on it.
    wait_for(lambda: abs(link.altitude_m() - TAKEOFF_ALT_M) < ALT_TOL_M, link.v.wall_seconds(15), "takeoff altitude")


def test_heartbeat_identifies_a_px4_quadrotor_in_hold_and_disarmed(vehicle_factory):
    link = Link(vehicle_factory())
    hb = link.hb
    assert hb.get_srcComponent() == 1
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert px4_mode(hb.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_LOITER)
    assert hb.mavlink_version == 3


def test_parameters_list_get_set_refuse_and_unknown(vehicle_factory):
    link = Link(vehicle_factory())
    m = link.m
    m.mav.param_request_list_send(link.v.sysid, 1)
    seen, total = {}, None
    end = time.monotonic() + 30
    while time.monotonic() < end and (total is None or len(seen) < total):
        pv = link.recv("PARAM_VALUE", 2)
        if pv:
            total = pv.param_count
            seen[pv.param_index] = pv.param_id
    assert total is not None and len(seen) == total, f"got {len(seen)} of {total}"
    names = set(seen.values())
    for required in ("MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "PLB_CTRL", "MPC_TILTMAX_AIR"):
        assert required in names

    def read(name):
        m.mav.param_request_read_send(link.v.sysid, 1, name.encode(), -1)
        return link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == name)

    tilt = read("MPC_TILTMAX_AIR")
    assert tilt.param_type == M.MAV_PARAM_TYPE_REAL32 and abs(tilt.param_value - 30.0) < 1e-6
    # Set in range: echoed with the new value.
    m.mav.param_set_send(link.v.sysid, 1, b"MPC_TILTMAX_AIR", 25.0, M.MAV_PARAM_TYPE_REAL32)
    echo = link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "MPC_TILTMAX_AIR")
    assert abs(echo.param_value - 25.0) < 1e-6
    # Out of range and NaN: refused, the old value echoed unchanged.
    for bad in (90.0, float("nan")):
        m.mav.param_set_send(link.v.sysid, 1, b"MPC_TILTMAX_AIR", bad, M.MAV_PARAM_TYPE_REAL32)
        echo = link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "MPC_TILTMAX_AIR")
        assert abs(echo.param_value - 25.0) < 1e-6
    assert abs(read("MPC_TILTMAX_AIR").param_value - 25.0) < 1e-6
    # An integer parameter uses PX4's bytewise encoding.
    ctrl = read("PLB_CTRL")
    assert ctrl.param_type == M.MAV_PARAM_TYPE_INT32
    # Unknown name: PARAM_ERROR, not silence.
    m.mav.param_request_read_send(link.v.sysid, 1, b"NO_SUCH_PARAM", -1)
    err = link.recv("PARAM_ERROR", 5)
    assert err is not None and err.param_id == "NO_SUCH_PARAM"


def test_unknown_command_is_unsupported(vehicle_factory):
    link = Link(vehicle_factory())
    assert link.command(31000) == M.MAV_RESULT_UNSUPPORTED  # MAV_CMD_WAYPOINT_USER_1


def hold_then_land_and_disarm(link):
    """Hold keeps the takeoff altitude for 5 s; LAND touches down and the vehicle disarms itself."""
    for _ in range(5):
        link.pump(link.v.wall_seconds(1))
        alt = link.altitude_m()
        assert abs(alt - TAKEOFF_ALT_M) < ALT_TOL_M, f"hold at {alt} m"
    assert link.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    ess = link.recv("EXTENDED_SYS_STATE", 90, cond=lambda e: e.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    assert ess is not None, "never landed"
    disarmed = link.recv("HEARTBEAT", 30, cond=lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert disarmed is not None, "no auto-disarm after landing"


def test_arm_takeoff_hold_land_and_auto_disarm(vehicle_factory):
    link = Link(vehicle_factory())
    wait_for(lambda: link.recv("SYS_STATUS", 1), 20, "SYS_STATUS")
    arm_and_take_off(link)
    assert link.recv("HEARTBEAT", 5, cond=lambda h: h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    hold_then_land_and_disarm(link)


def test_pid_takes_off_holds_and_lands_with_a_heavy_unknown_payload(vehicle_factory):
    """The base PID with 15 kg under the 17 kg it assumes (PLB_MASS): its hover-thrust estimate
    (PLB_PID_HTE) learns the mass in the air, not on the ground, so the takeoff reaches the
    altitude, Hold keeps it within the tolerance, and the landing disarms. Table 1's gains alone
    take about 8 s per e-fold to pick up the weight."""
    link = Link(vehicle_factory("--controller", "pid", "--payload-kg", "15", "--cable-m", "1"))
    wait_for(lambda: link.recv("SYS_STATUS", 1), 20, "SYS_STATUS")
    arm_and_take_off(link)
    hold_then_land_and_disarm(link)


def upload_mission(link, items):
    m = link.m
    m.mav.mission_count_send(link.v.sysid, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    sent = set()
    while True:
        req = link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 10)
        assert req is not None, "vehicle stopped requesting items"
        if req.get_type() == "MISSION_ACK":
            return req.type, sent
        seq = req.seq
        sent.add(seq)
        m.mav.send(items[seq])


def test_mission_uploaded_item_by_item_is_flown_to_its_last_item(vehicle_factory):
    link = Link(vehicle_factory())
    m = link.m
    home = link.recv("HOME_POSITION", 20)
    assert home is not None
    lat0, lon0 = home.latitude, home.longitude

    def wp(seq, cmd, dn_m=0.0, de_m=0.0, alt_m=5.0, p1=0.0):
        dlat = int(dn_m / 6378137.0 * 180 / math.pi * 1e7)
        dlon = int(de_m / (6378137.0 * math.cos(math.radians(lat0 / 1e7))) * 180 / math.pi * 1e7)
        return M.MAVLink_mission_item_int_message(
            link.v.sysid, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
            p1, 0.5, 0, float("nan"), lat0 + dlat, lon0 + dlon, alt_m, M.MAV_MISSION_TYPE_MISSION)

    items = [
        wp(0, M.MAV_CMD_NAV_TAKEOFF, alt_m=5.0),
        wp(1, M.MAV_CMD_NAV_WAYPOINT, 6.0, 0.0),
        wp(2, M.MAV_CMD_NAV_WAYPOINT, 6.0, 3.0),
        wp(3, M.MAV_CMD_NAV_WAYPOINT, 0.0, 3.0),
        wp(4, M.MAV_CMD_NAV_LAND, 0.0, 3.0, alt_m=0.0),
    ]
    result, requested = upload_mission(link, items)
    assert result == M.MAV_MISSION_ACCEPTED and requested == set(range(len(items)))
    # Download it back.
    m.mav.mission_request_list_send(link.v.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
    count = link.recv("MISSION_COUNT", 5)
    assert count.count == len(items)
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert link.command(M.MAV_CMD_MISSION_START, 0, len(items) - 1) == M.MAV_RESULT_ACCEPTED
    reached = []
    end = time.monotonic() + link.v.wall_seconds(240)
    while time.monotonic() < end and (not reached or reached[-1] < len(items) - 1):
        r = link.recv("MISSION_ITEM_REACHED", 2)
        if r is not None and (not reached or r.seq != reached[-1]):
            reached.append(r.seq)
    assert reached == list(range(len(items))), f"reached {reached}"
    disarmed = link.recv("HEARTBEAT", 60, cond=lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert disarmed is not None, "mission ending in LAND should disarm"


def test_invalid_mission_item_is_refused_and_the_old_mission_kept(vehicle_factory):
    link = Link(vehicle_factory())
    home = link.recv("HOME_POSITION", 20)
    good = [M.MAVLink_mission_item_int_message(link.v.sysid, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                home.latitude, home.longitude, 5.0, 0)]
    assert upload_mission(link, good)[0] == M.MAV_MISSION_ACCEPTED
    bad = [M.MAVLink_mission_item_int_message(link.v.sysid, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                               M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                               home.latitude, home.longitude, 5.0, 0),
           M.MAVLink_mission_item_int_message(link.v.sysid, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                               M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, float("nan"),
                                               900_000_000, home.longitude, 5.0, 0)]  # latitude 90.0000001°
    result, _ = upload_mission(link, bad)
    assert result != M.MAV_MISSION_ACCEPTED
    link.m.mav.mission_request_list_send(link.v.sysid, 1, 0)
    assert link.recv("MISSION_COUNT", 5).count == 1


def test_random_bytes_and_corrupted_frames_leave_the_vehicle_flying_and_answering(vehicle_factory):
    link = Link(vehicle_factory())
    arm_and_take_off(link)
    rng = random.Random(7)
    port = link.m.port
    # The vehicle's API link (it sends to our port from 14580+i).
    dest = ("127.0.0.1", 14580 + link.v.instance)
    good = link.m.mav.command_long_encode(link.v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(link.m.mav)
    for i in range(300):
        junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        if i % 3 == 0:
            # A valid frame with one payload byte flipped: the CRC must reject it.
            f = bytearray(good)
            f[12] ^= 0xFF
            junk = bytes(f)
        elif i % 3 == 1:
            # Garbage, then a valid frame in the same datagram: the valid one must still be read.
            junk = junk + good
        port.sendto(junk, dest)
    assert link.command(M.MAV_CMD_REQUEST_MESSAGE, 148) == M.MAV_RESULT_ACCEPTED
    assert link.recv("AUTOPILOT_VERSION", 5) is not None
    hb = link.recv("HEARTBEAT", 5)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert abs(link.altitude_m() - TAKEOFF_ALT_M) < ALT_TOL_M


def int_param_wire(v: int) -> float:
    """PX4's bytewise encoding: the int32's bits in the float field."""
    import struct

    return struct.unpack("<f", struct.pack("<i", v))[0]


def wire_int(f: float) -> int:
    import struct

    return struct.unpack("<i", struct.pack("<f", f))[0]


def set_ctrl(link, value):
    link.m.mav.param_set_send(link.v.sysid, 1, b"PLB_CTRL", int_param_wire(value), M.MAV_PARAM_TYPE_INT32)
    echo = link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "PLB_CTRL")
    assert echo is not None
    return wire_int(echo.param_value)


def test_offboard_follows_setpoints_falls_back_to_hold_and_controller_switches_only_disarmed_or_hovering(
    vehicle_factory,
):
    link = Link(vehicle_factory("--controller", "pid"))
    # Disarmed: the controller configuration may change.
    assert set_ctrl(link, 1) == 1  # pid-sogp
    arm_and_take_off(link)
    link.pump(link.v.wall_seconds(2))
    # Hovering in Hold: it may change too.
    assert set_ctrl(link, 4) == 4  # ibks

    # OFFBOARD without a setpoint stream is refused (PX4 and MAVSDK rely on this).
    assert link.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) != M.MAV_RESULT_ACCEPTED
    target = (3.0, 0.0, -TAKEOFF_ALT_M)
    pos_only = 0x0DF8  # ignore velocity, acceleration, yaw and yaw rate

    def send_setpoint():
        link.m.mav.set_position_target_local_ned_send(
            0, link.v.sysid, 1, M.MAV_FRAME_LOCAL_NED, pos_only, *target, 0, 0, 0, 0, 0, 0, 0, 0)

    for _ in range(25):
        send_setpoint()
        link.pump(0.02)
    assert link.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
    moved_off = False
    end = time.monotonic() + link.v.wall_seconds(30)
    refused_while_moving = None
    while time.monotonic() < end:
        send_setpoint()
        lp = link.recv("LOCAL_POSITION_NED", 0.2)
        if lp is None:
            continue
        if refused_while_moving is None and abs(lp.vx) > 0.5:
            # Manoeuvring in OFFBOARD: a controller switch is refused (the old value echoed).
            refused_while_moving = set_ctrl(link, 0) == 4
        if abs(lp.x - target[0]) < 0.2 and abs(lp.vx) < 0.1:
            moved_off = True
            break
    assert moved_off, "did not reach the offboard position"
    assert refused_while_moving, "PLB_CTRL changed while manoeuvring"
    hb = link.recv("HEARTBEAT", 2)
    assert px4_mode(hb.custom_mode)[0] == 6, "not in OFFBOARD"
    # Stop streaming: after COM_OF_LOSS_T the vehicle holds where it is.
    link.wait_mode(PX4_MAIN_AUTO, PX4_SUB_LOITER, timeout_s=link.v.wall_seconds(5))
    lp = link.recv("LOCAL_POSITION_NED", 2)
    assert abs(lp.x - target[0]) < 0.5 and abs(-lp.z - TAKEOFF_ALT_M) < ALT_TOL_M


def test_ftp_gets_a_nak_at_once_and_timesync_system_time_home_and_land_start_answer(vehicle_factory):
    link = Link(vehicle_factory())
    m = link.m
    # FTP OpenFileRO "@PARAM/param.pck" (MAVProxy's parameter download): NAK FileNotFound.
    path = b"@PARAM/param.pck"
    ftp = bytearray(251)
    ftp[0:2] = (7).to_bytes(2, "little")
    ftp[3], ftp[4] = 4, len(path)
    ftp[12 : 12 + len(path)] = path
    m.mav.file_transfer_protocol_send(0, link.v.sysid, 1, list(ftp))
    reply = link.recv("FILE_TRANSFER_PROTOCOL", 5)
    assert reply is not None, "no FTP reply"
    p = bytes(reply.payload)
    assert int.from_bytes(p[0:2], "little") == 8 and p[3] == 129 and p[5] == 4 and p[12] == 10  # NAK, FileNotFound
    # TIMESYNC: tc1 = the vehicle's boot time [ns], ts1 echoed.
    m.mav.timesync_send(0, 123456789)
    ts = link.recv("TIMESYNC", 5, cond=lambda t: t.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    st = link.recv("SYSTEM_TIME", 5)
    assert st is not None and st.time_boot_ms > 0 and st.time_unix_usec > 1_600_000_000 * 10**6
    assert link.command(410) == M.MAV_RESULT_ACCEPTED  # MAV_CMD_GET_HOME_POSITION
    assert link.recv("HOME_POSITION", 5) is not None
    # DO_LAND_START (MAVProxy's `land`): known, refused on the ground, not UNSUPPORTED.
    assert link.command(189) != M.MAV_RESULT_UNSUPPORTED


def test_rtl_from_16_m_away_at_8_m_climbs_no_higher_than_the_cone_and_lands_home(vehicle_factory):
    # RTL_CONE_ANG 45° (PX4's default): 16 m out the cone is 16 m high, well below RTL_RETURN_ALT 60 m.
    link = Link(vehicle_factory())
    gp = link.recv("GLOBAL_POSITION_INT", 10)
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    nan = float("nan")
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, 8.0) == M.MAV_RESULT_ACCEPTED
    wait_for(lambda: abs(link.altitude_m() - 8.0) < ALT_TOL_M, link.v.wall_seconds(40), "8 m")
    north_e7 = int(round(16.0 / 111_195.0 * 1e7))
    m = link.m
    m.mav.command_int_send(link.v.sysid, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, nan, gp.lat + north_e7, gp.lon, 8.0)
    wait_for(
        lambda: (lp := link.recv("LOCAL_POSITION_NED", 5)) and abs(lp.x - 16.0) < 0.3 and abs(lp.vx) < 0.1,
        link.v.wall_seconds(60),
        "16 m north",
    )
    assert link.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    max_alt, last = 0.0, None
    end = time.monotonic() + link.v.wall_seconds(120)
    while time.monotonic() < end:
        msg = link.recv(["LOCAL_POSITION_NED", "HEARTBEAT"], 5)
        if msg is None:
            continue
        if msg.get_type() == "LOCAL_POSITION_NED":
            max_alt, last = max(max_alt, -msg.z), msg
        elif not msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    else:
        raise AssertionError("RTL did not end disarmed")
    cone_alt_m = 16.0 / math.tan(math.radians(45.0))
    assert 8.0 + 1.0 < max_alt <= cone_alt_m + 0.3, f"climbed to {max_alt:.2f} m"
    assert math.hypot(last.x, last.y) < 0.5, f"landed {math.hypot(last.x, last.y):.2f} m from home"
