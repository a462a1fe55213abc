"""Mission files flown end to end: `plumb-sitl --mission FILE`, then arm and MISSION_START from
pymavlink; the tank (the PAYLOAD named value, the plant's payload mass) must empty only while the
mission sprays, at the sprayer's flow rate.

The files are the hand-written QGC ones of the Rust tests (sitl/tests/data/):

* spray_survey.plan: takeoff 5 m, speed 3 m/s, a dry leg to (8 N, -4 E) [item 2], DO_SET_SERVO 9
  1900 us (spray on, item 3), a QGC survey whose pre-computed items fly (10,0) [4] → (30,0) [6]
  → (30,6) [7] → (10,6) [8] with camera triggers (206), DO_SET_SERVO 9 1100 us (off, item 10),
  a dry leg to (0, 6) [11], RTL [12].
* spray_jump.waypoints (WPL 110, ArduPilot's home as line 0): takeoff [0], (10,0) [1],
  DO_SET_ACTUATOR set 1 = 1 (on) [2], (20,0) [3], (20,5) [4], set 1 = -1 (off) [5], DO_JUMP to
  [3] once [6], land at home [7].
"""

import os
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from conftest import BINARY  # noqa: E402
from test_pymavlink import Link, upload_mission  # noqa: E402

M = mavutil.mavlink
DATA = Path(__file__).resolve().parents[2] / "sitl" / "tests" / "data"
# The sprayer's flow (serve mode's --spray-flow-kg-s default: the paper's 0.15 kg/s) and the
# payload the vehicle starts with (--payload-kg default).
FLOW_KG_S = 0.15
PAYLOAD_KG = 10.0
# PAYLOAD is sent at 5 Hz: the mass read at an event is at most one sample (0.2 s) old, and
# the drop between two events is off by at most two samples' worth of flow.
SAMPLE_S = 0.2
DRY_TOL_KG = 1e-4
WET_TOL_KG = 2 * SAMPLE_S * FLOW_KG_S + 0.01


class Flight:
    """Everything the vehicle sends while a mission flies: mass samples, reached items, texts."""

    def __init__(self, link):
        self.link = link
        self.mass = []  # (t_s, kg) from PAYLOAD, time_boot_ms being simulated time
        self.reached = []  # (seq, t_s, kg)
        self.texts = []
        self.armed = None

    def fly_until_disarmed(self, sim_s):
        end = time.monotonic() + self.link.v.wall_seconds(sim_s)
        was_armed = False
        while time.monotonic() < end:
            msg = self.link.m.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_srcSystem() != self.link.v.sysid:
                continue
            kind = msg.get_type()
            if kind == "NAMED_VALUE_FLOAT" and msg.name == "PAYLOAD":
                self.mass.append((msg.time_boot_ms / 1000.0, msg.value))
            elif kind == "MISSION_ITEM_REACHED":
                if not self.reached or self.reached[-1][0] != msg.seq:
                    t, kg = self.mass[-1] if self.mass else (float("nan"), float("nan"))
                    self.reached.append((msg.seq, t, kg))
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "HEARTBEAT":
                armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                was_armed |= armed
                if was_armed and not armed:
                    return True
        return False

    def seqs(self):
        return [s for s, _, _ in self.reached]

    def at(self, seq, nth=0):
        """(t, kg) when item `seq` was reached the `nth` time."""
        hits = [(t, kg) for s, t, kg in self.reached if s == seq]
        return hits[nth]

    def report(self):
        return " ".join(f"{s}:{kg:.3f}kg@{t:.1f}s" for s, t, kg in self.reached)


def start_mission(link, count):
    link.m.mav.mission_request_list_send(link.v.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
    got = link.recv("MISSION_COUNT", 5)
    assert got is not None and got.count == count, f"the file's mission is on the vehicle ({got})"
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert link.command(M.MAV_CMD_MISSION_START, 0, count - 1) == M.MAV_RESULT_ACCEPTED


def fly_file(vehicle_factory, name, count):
    """Start a vehicle with `--mission name`, fly its `count` items until it disarms."""
    link = Link(vehicle_factory("--mission", str(DATA / name)))
    start_mission(link, count)
    f = Flight(link)
    assert f.fly_until_disarmed(400), f"{name}: did not end disarmed; reached {f.report()}"
    print(f"{name}: tank at each item reached:", f.report(), "landed with", f.mass[-1])
    return f


def sprayed_as_the_flow_says(f, seq_on, seq_off):
    """The mass lost between reaching `seq_on` and `seq_off` is the flow times the time between."""
    (t_on, kg_on), (t_off, kg_off) = f.at(seq_on), f.at(seq_off)
    expected = FLOW_KG_S * (t_off - t_on)
    assert abs((kg_on - kg_off) - expected) < WET_TOL_KG, f"sprayed {kg_on - kg_off:.3f} kg, flow says {expected:.3f}"
    return expected, kg_off


def test_plan_survey_sprays_only_on_its_spray_legs(vehicle_factory):
    # With its geofence and rally point (the same survey inside the fence).
    f = fly_file(vehicle_factory, "spray_survey_fence.plan", 13)
    # Navigation items only (the DO items, camera triggers and RTL are not reported).
    assert f.seqs() == [0, 2, 4, 6, 7, 8, 11], f.report()
    # Dry: from the start through the takeoff and the first leg (the spray goes on at item 3).
    start_kg = f.mass[0][1]
    assert abs(start_kg - PAYLOAD_KG) < DRY_TOL_KG
    assert abs(f.at(2)[1] - PAYLOAD_KG) < DRY_TOL_KG, f.report()
    # Wet: from item 2 (spray on follows at once) to item 8 (spray off, two DO items later),
    # at the flow rate over the simulated time between them.
    expected, kg_off = sprayed_as_the_flow_says(f, 2, 8)
    assert expected > 2.0, f"the survey legs sprayed only {expected:.2f} kg"
    # Every survey leg sprayed: the mass falls on each of them.
    for a, b in [(2, 4), (4, 6), (6, 7), (7, 8)]:
        assert f.at(b)[1] < f.at(a)[1] - 0.05, f"leg {a}->{b} did not spray: {f.report()}"
    # Dry again: the leg to item 11, RTL and the landing.
    assert abs(f.mass[-1][1] - kg_off) < WET_TOL_KG / 2, f"{f.mass[-1]} after {kg_off}"
    assert abs(f.at(11)[1] - f.mass[-1][1]) < DRY_TOL_KG, f.report()


def test_wpl_mission_sprays_with_do_set_actuator_and_repeats_its_jump_dry(vehicle_factory):
    f = fly_file(vehicle_factory, "spray_jump.waypoints", 8)
    # The jump flies items 3 and 4 once more, then the landing.
    assert f.seqs() == [0, 1, 3, 4, 3, 4, 7], f.report()
    assert abs(f.at(1)[1] - PAYLOAD_KG) < DRY_TOL_KG, f.report()
    sprayed_as_the_flow_says(f, 1, 4)
    # The second lap is dry: the sprayer was switched off at item 5 and the jump goes back to 3.
    assert abs(f.at(4, 1)[1] - f.at(3, 1)[1]) < DRY_TOL_KG, f.report()
    assert abs(f.mass[-1][1] - f.at(4, 1)[1]) < DRY_TOL_KG, f.report()


def test_a_refused_item_gets_a_statustext_naming_it_and_camera_items_one_text_per_kind(vehicle_factory):
    link = Link(vehicle_factory())
    home = link.recv("HOME_POSITION", 20)
    assert home is not None

    def item(seq, cmd, p1=0.0, p2=0.0, frame=M.MAV_FRAME_MISSION, lat=0, lon=0, alt=0.0):
        return M.MAVLink_mission_item_int_message(link.v.sysid, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0,
                                                  lat, lon, alt, M.MAV_MISSION_TYPE_MISSION)

    wp = item(0, M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
              lat=home.latitude, lon=home.longitude, alt=5.0)
    # Servo 5 is not the sprayer (PLB_SPRAY_SERVO = 9): INVALID_PARAM1 and a text naming item 1.
    result, _ = upload_mission(link, [wp, item(1, M.MAV_CMD_DO_SET_SERVO, 5, 1900)])
    assert result == M.MAV_MISSION_INVALID_PARAM1
    text = link.recv("STATUSTEXT", 5, cond=lambda t: "DO_SET_SERVO" in t.text)
    assert text is not None and text.text == "Item 1 DO_SET_SERVO: not PLB_SPRAY_SERVO", text
    # DO_JUMP repeating forever (ArduPilot's -1): loops must be bounded.
    result, _ = upload_mission(link, [wp, item(1, M.MAV_CMD_DO_JUMP, 0, -1)])
    assert result == M.MAV_MISSION_INVALID_PARAM2
    text = link.recv("STATUSTEXT", 5, cond=lambda t: "DO_JUMP" in t.text)
    assert text is not None and text.text == "Item 1 DO_JUMP: repeat not in 0..1000", text
    # A survey's camera items are accepted, each kind said once.
    cams = [wp, item(1, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, 25), item(2, M.MAV_CMD_DO_CHANGE_SPEED, 1, 3),
            item(3, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, 0), item(4, M.MAV_CMD_IMAGE_START_CAPTURE)]
    result, _ = upload_mission(link, cams)
    assert result == M.MAV_MISSION_ACCEPTED
    texts = []
    end = time.monotonic() + 3
    while time.monotonic() < end:
        t = link.recv("STATUSTEXT", 0.5)
        if t is not None and "ignored" in t.text:
            texts.append(t.text)
    assert texts == ["Mission: DO_SET_CAM_TRIGG_DIST ignored (no camera)",
                     "Mission: IMAGE_START_CAPTURE ignored (no camera)"], texts


def test_a_plans_geofence_and_rally_point_are_on_the_vehicle_and_guard_it(vehicle_factory):
    # spray_survey_fence.plan: the survey inside a 4-vertex inclusion polygon, a 5 m exclusion
    # circle 20 m N 20 m E of home, a rally point 10 m above the field. Loaded at start, they
    # download as uploads of mission types 1 and 2 would, beside the mission.
    from test_fence import download
    link = Link(vehicle_factory("--mission", str(DATA / "spray_survey_fence.plan")))
    fence = download(link, M.MAV_MISSION_TYPE_FENCE)
    assert [i.command for i in fence] == [M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4 + [
        M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    rally = download(link, M.MAV_MISSION_TYPE_RALLY)
    assert [i.command for i in rally] == [M.MAV_CMD_NAV_RALLY_POINT]
    link.m.mav.mission_request_list_send(link.v.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
    got = link.recv("MISSION_COUNT", 5, cond=lambda c: c.mission_type == M.MAV_MISSION_TYPE_MISSION)
    assert got is not None and got.count == 13
