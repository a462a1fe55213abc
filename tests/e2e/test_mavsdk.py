"""MAVSDK-Python 4.x (the native binding) flying a spraying mission with the 10 kg payload.

Connect on udpin://0.0.0.0:14540+i, wait for health, arm, take off, upload a boustrophedon
spraying mission, fly it to the end while checking from telemetry that the vehicle stays within
a corridor around the lanes, return to launch, land and disarm.
"""

import asyncio
import math

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import LandedState, TelemetryAsync

# The spraying pattern: three 20 m lanes along North, 4 m apart, at 5 m, 3 m/s.
LANE_M, SPACING_M, LANES, ALT_M, SPEED_M_S = 20.0, 4.0, 3, 5.0, 3.0
# Horizontal corridor around the straight lines between consecutive waypoints [m].
CORRIDOR_M = 2.0
EARTH_R_M = 6378137.0


def lanes():
    """Boustrophedon waypoints as (north, east) metres from home."""
    pts = []
    for k in range(LANES):
        e = k * SPACING_M
        ends = [(0.0, e), (LANE_M, e)]
        pts += ends if k % 2 == 0 else ends[::-1]
    return pts


def to_ne(lat, lon, lat0, lon0):
    n = math.radians(lat - lat0) * EARTH_R_M
    e = math.radians(lon - lon0) * EARTH_R_M * math.cos(math.radians(lat0))
    return n, e


def dist_to_segment(p, a, b):
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    cx, cy = a[0] + t * ax, a[1] + t * ay
    return math.hypot(p[0] - cx, p[1] - cy)


async def first(agen):
    try:
        return await agen.__anext__()
    finally:
        await agen.aclose()


async def wait_until(agen, pred, timeout):
    async def inner():
        async for v in agen:
            if pred(v):
                return v

    try:
        return await asyncio.wait_for(inner(), timeout)
    finally:
        await agen.aclose()


async def fly_spraying_mission(v):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{v.api_port}")
        drone = await mavsdk.first_autopilot(timeout_s=30.0)
        assert drone is not None, "no autopilot"
        action, tel, mission = ActionAsync(drone), TelemetryAsync(drone), MissionAsync(drone)
        health = await wait_until(
            tel.subscribe_health(),
            lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable and h.is_local_position_ok,
            60,
        )
        assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok

        home = await first(tel.subscribe_home())
        lat0, lon0 = home.latitude_deg, home.longitude_deg
        pts = lanes()
        items = []
        for n, e in pts:
            lat = lat0 + math.degrees(n / EARTH_R_M)
            lon = lon0 + math.degrees(e / (EARTH_R_M * math.cos(math.radians(lat0))))
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=ALT_M,
                                     speed_m_s=SPEED_M_S, is_fly_through=False, acceptance_radius_m=1.0))
        await mission.set_return_to_launch_after_mission(False)
        await mission.upload_mission(MissionPlan(items))

        await action.arm()
        await action.takeoff()
        await wait_until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 0.9 * 2.5, v.wall_seconds(60))

        await mission.start_mission()
        worst = 0.0
        samples = 0
        segments = list(zip(pts[:-1], pts[1:]))

        async def watch_corridor():
            nonlocal worst, samples
            async for p in tel.subscribe_position():
                pos = to_ne(p.latitude_deg, p.longitude_deg, lat0, lon0)
                d = min(dist_to_segment(pos, a, b) for a, b in segments)
                # Only judge once the vehicle is on the pattern (after reaching the first waypoint).
                if samples > 0 or math.hypot(pos[0] - pts[0][0], pos[1] - pts[0][1]) < 1.5:
                    samples += 1
                    worst = max(worst, d)

        watcher = asyncio.ensure_future(watch_corridor())
        try:
            await wait_until(mission.subscribe_mission_progress(), lambda m: m.current == m.total,
                             v.wall_seconds(400))
        finally:
            watcher.cancel()
        assert await mission.is_mission_finished()
        assert samples > 50, "too few position samples on the pattern"
        assert worst < CORRIDOR_M, f"left the {CORRIDOR_M} m corridor by {worst:.2f} m"

        await action.return_to_launch()
        await wait_until(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, v.wall_seconds(200))
        await wait_until(tel.subscribe_armed(), lambda a: not a, v.wall_seconds(60))
        p = await first(tel.subscribe_position())
        assert math.hypot(*to_ne(p.latitude_deg, p.longitude_deg, lat0, lon0)) < 1.0, "did not land at home"
        print(f"spraying mission: worst cross-track {worst:.2f} m over {samples} samples")
        return worst


def test_mavsdk_flies_a_spraying_mission_with_the_payload_inside_the_corridor(vehicle_factory):
    v = vehicle_factory("--payload-kg", "10", "--controller", "ibks-sogp")
    worst = asyncio.run(fly_spraying_mission(v))
    assert worst < CORRIDOR_M
