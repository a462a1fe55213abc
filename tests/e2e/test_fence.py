"""Geofence and rally points against the real plumb-sitl binary (pymavlink, MAVSDK).

PX4's names and semantics: fence and rally lists travel with the mission protocol (mission types 1
and 2), every setpoint source is checked before it is accepted, a breach in the air is acted on
(GF_ACTION, default 2: Hold) and shows in HEARTBEAT (MAV_STATE_CRITICAL) and SYS_STATUS
(MAV_SYS_STATUS_GEOFENCE health cleared), and RTL lands at the closest of home and the rally points.
"""

import asyncio
import math
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from conftest import wait_for  # noqa: E402
from test_pymavlink import PX4_MAIN_AUTO, PX4_SUB_LOITER, Link, arm_and_take_off, px4_mode  # noqa: E402

M = mavutil.mavlink
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
EARTH_R_M = 6371000.0  # PX4's mean radius: the vehicle's projection about home
HALF_M = 30.0  # the inclusion square is ±30 m about home
HOLE = (15.0, 15.0, 5.0)  # exclusion circle: north, east, radius [m]
RALLY_NE = (25.0, 0.0)
GEOFENCE_BIT = M.MAV_SYS_STATUS_GEOFENCE
VEL_ONLY = 0x0DC7  # SET_POSITION_TARGET type mask: velocity only


def offset(home, north_m, east_m):
    """degE7 latitude/longitude `north_m`, `east_m` from `home` (HOME_POSITION)."""
    dlat = north_m / EARTH_R_M * 180 / math.pi * 1e7
    dlon = east_m / (EARTH_R_M * math.cos(math.radians(home.latitude / 1e7))) * 180 / math.pi * 1e7
    return home.latitude + int(round(dlat)), home.longitude + int(round(dlon))


def item(link, seq, cmd, lat, lon, p1=0.0, alt=0.0, mission_type=FENCE, frame=M.MAV_FRAME_GLOBAL_INT):
    return M.MAVLink_mission_item_int_message(
        link.v.sysid, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, lat, lon, alt, mission_type)


def fence_items(link, home):
    corners = [(-HALF_M, -HALF_M), (HALF_M, -HALF_M), (HALF_M, HALF_M), (-HALF_M, HALF_M)]
    items = [item(link, k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, *offset(home, n, e), p1=4)
             for k, (n, e) in enumerate(corners)]
    items.append(item(link, 4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, *offset(home, HOLE[0], HOLE[1]), p1=HOLE[2]))
    return items


def rally_items(link, home, ne=RALLY_NE):
    return [item(link, 0, M.MAV_CMD_NAV_RALLY_POINT, *offset(home, *ne), alt=10.0, mission_type=RALLY,
                 frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)]


def upload(link, items, mission_type):
    """The mission protocol for `mission_type`; returns the MISSION_ACK."""
    link.m.mav.mission_count_send(link.v.sysid, 1, len(items), mission_type)
    while True:
        msg = link.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 10)
        assert msg is not None, "vehicle stopped answering the upload"
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert msg.mission_type == mission_type, "the request must carry the mission type"
        link.m.mav.send(items[msg.seq])


def download(link, mission_type):
    link.m.mav.mission_request_list_send(link.v.sysid, 1, mission_type)
    count = link.recv("MISSION_COUNT", 5, cond=lambda c: c.mission_type == mission_type)
    assert count is not None, "no MISSION_COUNT"
    out = []
    for seq in range(count.count):
        link.m.mav.mission_request_int_send(link.v.sysid, 1, seq, mission_type)
        it = link.recv("MISSION_ITEM_INT", 5, cond=lambda i, s=seq: i.seq == s)
        assert it is not None, f"no item {seq}"
        out.append(it)
    link.m.mav.mission_ack_send(link.v.sysid, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return out


def wire(i):
    return (i.command, i.frame, i.x, i.y, struct.pack("<f", i.param1), struct.pack("<f", i.z), i.mission_type)


def texts(link, wall_s):
    out, end = [], time.monotonic() + wall_s
    while time.monotonic() < end:
        t = link.recv("STATUSTEXT", 0.1)
        if t is not None:
            out.append(t.text)
    return out


def reposition(link, home, north_m, east_m, alt_m):
    lat, lon = offset(home, north_m, east_m)
    # Resent when no COMMAND_ACK comes, as the command protocol's senders do (Link.command).
    for _ in range(3):
        link.m.mav.command_int_send(link.v.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION,
                                    0, 0, -1, 1, 0, float("nan"), lat, lon, alt_m)
        ack = link.recv("COMMAND_ACK", 5, cond=lambda a: a.command == M.MAV_CMD_DO_REPOSITION)
        if ack is not None:
            return ack.result
    raise AssertionError("no COMMAND_ACK for DO_REPOSITION in 3 attempts")


def fenced_vehicle(vehicle_factory):
    link = Link(vehicle_factory())
    home = link.recv("HOME_POSITION", 20)
    assert home is not None
    assert upload(link, fence_items(link, home), FENCE).type == M.MAV_MISSION_ACCEPTED
    return link, home


def test_fence_and_rally_upload_download_identical_and_invalid_lists_refused_naming_the_item(vehicle_factory):
    link, home = fenced_vehicle(vehicle_factory)
    ack = upload(link, rally_items(link, home), RALLY)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, RALLY)
    assert [wire(i) for i in download(link, FENCE)] == [wire(i) for i in fence_items(link, home)]
    assert [wire(i) for i in download(link, RALLY)] == [wire(i) for i in rally_items(link, home)]
    # The mission list is untouched by them.
    link.m.mav.mission_request_list_send(link.v.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
    assert link.recv("MISSION_COUNT", 5, cond=lambda c: c.mission_type == 0).count == 0

    # A polygon that claims 4 vertices but has 3, then a 2-vertex polygon: refused, the old fence stays.
    bad = fence_items(link, home)[:3] + [fence_items(link, home)[4]]
    bad[3].seq = 3
    ack = upload(link, bad, FENCE)
    assert ack.type == M.MAV_MISSION_INVALID_PARAM1 and ack.mission_type == FENCE
    said = texts(link, 1.0)
    assert any(t.startswith("Fence item 3:") and "vertex" in t for t in said), said
    two = [item(link, k, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, *offset(home, k, 0), p1=2) for k in range(2)]
    assert upload(link, two, FENCE).type == M.MAV_MISSION_INVALID_PARAM1
    assert any("polygon needs 3 vertices" in t for t in texts(link, 1.0))
    nan_radius = [item(link, 0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, home.latitude, home.longitude, p1=float("nan"))]
    assert upload(link, nan_radius, FENCE).type != M.MAV_MISSION_ACCEPTED
    far = [item(link, 0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, *offset(home, 50_000, 0), p1=10)]
    assert upload(link, far, FENCE).type != M.MAV_MISSION_ACCEPTED
    assert any("too far from home" in t for t in texts(link, 1.0))
    assert len(download(link, FENCE)) == 5
    # A mission item in a fence upload is unsupported.
    wrong = [item(link, 0, M.MAV_CMD_NAV_WAYPOINT, home.latitude, home.longitude, alt=5)]
    assert upload(link, wrong, FENCE).type == M.MAV_MISSION_UNSUPPORTED
    # Clearing one type leaves the other.
    link.m.mav.mission_clear_all_send(link.v.sysid, 1, RALLY)
    assert link.recv("MISSION_ACK", 5, cond=lambda a: a.mission_type == RALLY).type == M.MAV_MISSION_ACCEPTED
    assert download(link, RALLY) == [] and len(download(link, FENCE)) == 5


def test_setpoints_outside_the_fence_are_refused_with_a_reason(vehicle_factory):
    link, home = fenced_vehicle(vehicle_factory)
    # A mission with its second waypoint outside is refused (PX4), naming the item.
    wp = lambda seq, n, e: item(link, seq, M.MAV_CMD_NAV_WAYPOINT, *offset(home, n, e), alt=5,  # noqa: E731
                                mission_type=0, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    ack = upload(link, [wp(0, 10, 0), wp(1, 40, 0)], M.MAV_MISSION_TYPE_MISSION)
    assert ack.type == M.MAV_MISSION_DENIED
    assert any(t.startswith("Mission item 1: outside") for t in texts(link, 1.0))
    assert upload(link, [wp(0, 10, 0), wp(1, 20, -20)], 0).type == M.MAV_MISSION_ACCEPTED

    arm_and_take_off(link)
    assert reposition(link, home, 40.0, 0.0, 2.5) == M.MAV_RESULT_DENIED
    assert any("Geofence: target outside the fence" in t for t in texts(link, 1.0))
    assert reposition(link, home, HOLE[0], HOLE[1], 2.5) == M.MAV_RESULT_DENIED
    assert any("exclusion" in t for t in texts(link, 1.0))
    assert reposition(link, home, 5.0, -5.0, 2.5) == M.MAV_RESULT_ACCEPTED
    # Offboard positions outside are dropped (said once a second): OFFBOARD is then refused for
    # lack of a valid setpoint stream.
    said, t0 = [], time.monotonic()
    for _ in range(20):
        link.m.mav.set_position_target_local_ned_send(0, link.v.sysid, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                                      45.0, 0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)
        said += texts(link, 0.02)
    assert link.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) != M.MAV_RESULT_ACCEPTED
    said += texts(link, 0.5)
    n, sim_s = sum("Geofence: target outside the fence" in t for t in said), link.v.sim_seconds(time.monotonic() - t0)
    assert 1 <= n <= sim_s + 1 and n < 20, f"{n} texts in {sim_s:.1f} s for 20 refused setpoints"


def test_a_breach_is_acted_on_within_one_second_of_sim_time(vehicle_factory):
    link, home = fenced_vehicle(vehicle_factory)
    arm_and_take_off(link)
    # LOCAL_POSITION_NED at 50 Hz, to time the reaction on the vehicle's clock.
    link.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000)
    sys = link.recv("SYS_STATUS", 5)
    assert sys.onboard_control_sensors_present & GEOFENCE_BIT and sys.onboard_control_sensors_health & GEOFENCE_BIT

    def send():
        link.m.mav.set_position_target_local_ned_send(0, link.v.sysid, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY,
                                                      0, 0, 0, 0, -2.0, 0, 0, 0, 0, 0, 0)

    for _ in range(25):
        send()
        link.pump(0.02)
    assert link.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
    # West at 2 m/s toward the west edge (east = -30 m).
    first_out_ms, action_ms, said, breach_hb = None, None, [], None
    end = time.monotonic() + link.v.wall_seconds(60)
    while time.monotonic() < end and action_ms is None:
        if breach_hb is None:
            send()
        msg = link.recv(["LOCAL_POSITION_NED", "HEARTBEAT", "STATUSTEXT"], 0.05)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            if first_out_ms is None and msg.y < -HALF_M:
                first_out_ms = msg.time_boot_ms
            if breach_hb is not None:
                action_ms = msg.time_boot_ms
        elif kind == "HEARTBEAT" and px4_mode(msg.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_LOITER):
            breach_hb = msg
        elif kind == "STATUSTEXT":
            said.append(msg.text)
    assert first_out_ms is not None and action_ms is not None, "no breach or no Hold"
    reaction_s = (action_ms - first_out_ms) / 1000.0
    print(f"breach: first sample outside at {first_out_ms} ms, Hold reported by {action_ms} ms: "
          f"{reaction_s:.3f} s (upper bound, 50 Hz samples)")
    assert reaction_s <= 1.0, f"reaction {reaction_s:.3f} s"
    assert breach_hb.system_status == M.MAV_STATE_CRITICAL
    said += texts(link, 0.5)
    assert any(t == "Fence breach: outside the inclusion fence, hold" for t in said), said
    sys = link.recv("SYS_STATUS", 5)
    assert sys.onboard_control_sensors_present & GEOFENCE_BIT
    assert not sys.onboard_control_sensors_health & GEOFENCE_BIT, "geofence health must show the breach"
    # It stopped near the edge; a reposition back inside is accepted and clears the breach.
    lp = link.recv("LOCAL_POSITION_NED", 5)
    wait_for(lambda: abs(link.recv("LOCAL_POSITION_NED", 2).vy) < 0.1, link.v.wall_seconds(20), "stop")
    lp = link.recv("LOCAL_POSITION_NED", 5)
    assert -HALF_M - 6.0 < lp.y < -HALF_M, f"held at east {lp.y:.1f} m"
    assert reposition(link, home, 0.0, -20.0, 2.5) == M.MAV_RESULT_ACCEPTED
    wait_for(lambda: (h := link.recv("HEARTBEAT", 2)) and h.system_status == M.MAV_STATE_ACTIVE,
             link.v.wall_seconds(30), "breach cleared")


def test_rtl_lands_at_the_closest_rally_point(vehicle_factory):
    link = Link(vehicle_factory())
    home = link.recv("HOME_POSITION", 20)
    assert upload(link, rally_items(link, home), RALLY).type == M.MAV_MISSION_ACCEPTED
    arm_and_take_off(link)
    assert reposition(link, home, 20.0, 0.0, 2.5) == M.MAV_RESULT_ACCEPTED
    wait_for(lambda: (lp := link.recv("LOCAL_POSITION_NED", 5)) and abs(lp.x - 20.0) < 0.3 and abs(lp.vx) < 0.1,
             link.v.wall_seconds(60), "20 m north")
    assert link.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    last, end = None, time.monotonic() + link.v.wall_seconds(120)
    while time.monotonic() < end:
        msg = link.recv(["LOCAL_POSITION_NED", "HEARTBEAT"], 5)
        if msg is None:
            continue
        if msg.get_type() == "LOCAL_POSITION_NED":
            last = msg
        elif not msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    else:
        raise AssertionError("RTL did not end disarmed")
    d = math.hypot(last.x - RALLY_NE[0], last.y - RALLY_NE[1])
    assert d < 0.5, f"landed {d:.2f} m from the rally point ({last.x:.2f}, {last.y:.2f})"


def set_param(link, name, value):
    link.m.mav.param_set_send(link.v.sysid, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    pv = link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == name)
    assert pv is not None and pv.param_value == value, f"{name} not set"


def test_gf_max_distances_refuse_a_reposition_5_km_away_and_a_climb_to_200_m(vehicle_factory):
    # Issue 11: both were accepted.
    link = Link(vehicle_factory())
    home = link.recv("HOME_POSITION", 20)
    set_param(link, "GF_MAX_HOR_DIST", 100.0)
    set_param(link, "GF_MAX_VER_DIST", 100.0)
    arm_and_take_off(link)
    assert reposition(link, home, 5000.0, 0.0, 2.5) == M.MAV_RESULT_DENIED
    assert any("GF_MAX_HOR_DIST" in t for t in texts(link, 1.0))
    assert reposition(link, home, 0.0, 0.0, 200.0) == M.MAV_RESULT_DENIED
    nan = float("nan")
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, home.altitude / 1000.0 + 200.0) \
        == M.MAV_RESULT_DENIED
    assert any("GF_MAX_VER_DIST" in t for t in texts(link, 1.0))
    assert reposition(link, home, 50.0, 0.0, 20.0) == M.MAV_RESULT_ACCEPTED


def test_mavsdk_geofence_plugin_uploads_a_fence_the_vehicle_enforces(vehicle_factory):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.geofence import Circle, FenceType, GeofenceAsync, GeofenceData, Point, Polygon

    v = vehicle_factory()

    async def run():
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{v.api_port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        await asyncio.sleep(1.0)
        geofence = GeofenceAsync(system)
        lat0, lon0 = 47.397742, 8.545594  # the SITL's default home

        def pt(n, e):
            return Point(lat0 + math.degrees(n / EARTH_R_M),
                         lon0 + math.degrees(e / (EARTH_R_M * math.cos(math.radians(lat0)))))

        square = [pt(-HALF_M, -HALF_M), pt(HALF_M, -HALF_M), pt(HALF_M, HALF_M), pt(-HALF_M, HALF_M)]
        data = GeofenceData([Polygon(square, FenceType.INCLUSION)], [Circle(pt(*HOLE[:2]), HOLE[2], FenceType.EXCLUSION)])
        await geofence.upload_geofence(data)
        await geofence.clear_geofence()
        await geofence.upload_geofence(data)

    asyncio.run(asyncio.wait_for(run(), 60))
    link = Link(v)
    got = download(link, FENCE)
    assert [(i.command, int(i.param1)) for i in got] == [(M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4)] * 4 + [
        (M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, int(HOLE[2]))]
    home = link.recv("HOME_POSITION", 20)
    # Disarmed, a mission outside is refused: the fence MAVSDK uploaded is the one in force.
    wp = item(link, 0, M.MAV_CMD_NAV_WAYPOINT, *offset(home, 40, 0), alt=5, mission_type=0,
              frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    assert upload(link, [wp], 0).type == M.MAV_MISSION_DENIED
