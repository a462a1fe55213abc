"""Issue 11, links and guards: each item of its list against the real plumb-sitl over UDP.

Strangers are plain UDP sockets on ephemeral ports sending frames packed by pymavlink as another
system (sysid 42). Figures (ACK and read percentages) are printed; run with ``-s`` to see them.
"""

import socket
import threading
import time

from pymavlink.generator.mavcrc import x25crc

from conftest import wait_for
from test_pymavlink import ALT_TOL_M, TAKEOFF_ALT_M, M, Link, arm_and_take_off, upload_mission

STRANGER_SYSID = 42


class Stranger:
    """Another system on its own UDP port, sending to the vehicle's API link."""

    def __init__(self, link, sysid=STRANGER_SYSID):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", 14580 + link.v.instance)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)

    def pack(self, msg, v1=False):
        return msg.pack(self.mav, force_mavlink1=v1)

    def send(self, data: bytes):
        self.sock.sendto(data, self.dest)

    def recv(self, kind, timeout_s=5.0, cond=None):
        """The first `kind` message from the vehicle on this stranger's own port (replies go to
        whoever asked, not to the ground station holding the link)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                time.sleep(0.01)
                continue
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == kind and (cond is None or cond(msg)):
                    return msg
        return None

    def received(self) -> int:
        n = 0
        while True:
            try:
                self.sock.recvfrom(4096)
                n += 1
            except BlockingIOError:
                return n


def param_error_or_echo(link, name, timeout_s=5):
    return link.recv(["PARAM_ERROR", "PARAM_VALUE"], timeout_s, cond=lambda p: p.param_id == name)


def test_in_flight_airframe_parameters_are_refused_with_a_reason_and_the_hover_holds(vehicle_factory):
    # Issue 11.1: PLB_FMAX=0.1 (MAVLink 1, sysid 42) in a hover dropped the vehicle; PLB_FMIN=1000
    # too; PLB_MASS=200 climbed it to 242 m.
    link = Link(vehicle_factory())
    arm_and_take_off(link)
    # A ground station heartbeats at 1 Hz; a peer that talks keeps the link from the stranger.
    link.heartbeat()
    s = Stranger(link)
    s.send(s.pack(M.MAVLink_param_set_message(link.v.sysid, 1, b"PLB_FMAX", 0.1, M.MAV_PARAM_TYPE_REAL32), v1=True))
    for name, bad in (("PLB_FMIN", 1000.0), ("PLB_MASS", 200.0)):
        link.m.mav.param_set_send(link.v.sysid, 1, name.encode(), bad, M.MAV_PARAM_TYPE_REAL32)
        err = link.recv("PARAM_ERROR", 5, cond=lambda p, n=name: p.param_id == n)
        assert err is not None and err.error == M.MAV_PARAM_ERROR_PERMISSION_DENIED, name
        echo = link.recv("PARAM_VALUE", 5, cond=lambda p, n=name: p.param_id == n)
        assert echo is not None and echo.param_value != bad
    text = link.recv("STATUSTEXT", 5, cond=lambda t: "disarmed" in t.text)
    assert text is not None, "no reason given"
    link.pump(link.v.wall_seconds(5))
    alt = link.altitude_m()
    assert abs(alt - TAKEOFF_ALT_M) < ALT_TOL_M, f"hover left for {alt} m"
    for name, default in (("PLB_FMAX", 132.4), ("PLB_FMIN", 6.6), ("PLB_MASS", 17.0)):
        link.m.mav.param_request_read_send(link.v.sysid, 1, name.encode(), -1)
        pv = link.recv("PARAM_VALUE", 5, cond=lambda p, n=name: p.param_id == n)
        assert abs(pv.param_value - default) < 1e-3, name


def test_a_lone_start_marker_from_a_stranger_does_not_take_the_link(vehicle_factory):
    # Issue 11.2: b"\xfd" from any address made the vehicle send everything there.
    link = Link(vehicle_factory())
    assert link.command(M.MAV_CMD_REQUEST_MESSAGE, 148) == M.MAV_RESULT_ACCEPTED
    s = Stranger(link)
    for _ in range(20):
        s.send(b"\xfd")
    link.pump(link.v.wall_seconds(2))
    assert link.recv("HEARTBEAT", 5) is not None
    assert link.command(M.MAV_CMD_REQUEST_MESSAGE, 148) == M.MAV_RESULT_ACCEPTED
    assert s.received() == 0, "the stranger got the vehicle's traffic"


def flagged_signed_without_trailer(link, msg):
    """`msg` packed with the signed flag and a CRC over it, but without the 13-byte trailer."""
    buf = bytearray(msg.pack(link.m.mav))
    buf[2] |= 0x01
    crc = x25crc(bytes(buf[1:-2]))
    crc.accumulate(bytes([msg.crc_extra]))
    buf[-2:] = crc.crc.to_bytes(2, "little")
    return bytes(buf)


def test_a_frame_flagged_signed_without_its_signature_runs_nothing_and_eats_nothing(vehicle_factory):
    # Issue 11.3: it was executed and took 13 bytes of the next datagram: 20/20 requests lost.
    link = Link(vehicle_factory())
    port = link.m.port
    dest = ("127.0.0.1", 14580 + link.v.instance)
    rtl = M.MAVLink_command_long_message(link.v.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    lost = 0
    for _ in range(20):
        port.sendto(flagged_signed_without_trailer(link, rtl), dest)
        link.m.mav.command_long_send(link.v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        if link.recv("COMMAND_ACK", 3, cond=lambda a: a.command == M.MAV_CMD_REQUEST_MESSAGE) is None:
            lost += 1
    print(f"\nflagged-unsigned then request: {20 - lost}/20 requests answered")
    assert lost == 0
    hb = link.recv("HEARTBEAT", 5)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "the flagged frame armed the vehicle"


def test_acks_and_reads_survive_a_read_burst_and_a_flood_from_other_ports(vehicle_factory):
    # Issue 11.4: 20 datagrams of 40 PARAM_REQUEST_READ then a COMMAND_LONG lost the ACK 20/20;
    # a PARAM_REQUEST_LIST flood from 20 ports left the GCS 1/50 of its reads, a
    # MISSION_REQUEST_LIST flood nothing.
    link = Link(vehicle_factory())
    m = link.m
    port = m.port
    dest = ("127.0.0.1", 14580 + link.v.instance)
    # A ground station heartbeats at 1 Hz: that is how the vehicle knows whose replies to keep.
    link.heartbeat()
    last_hb = time.monotonic()

    def heartbeat_1hz():
        nonlocal last_hb
        if time.monotonic() - last_hb >= 1.0:
            link.heartbeat()
            last_hb = time.monotonic()

    names = [b"MIS_TAKEOFF_ALT", b"RTL_RETURN_ALT", b"MPC_XY_VEL_MAX", b"PLB_ATT_WN", b"PLB_MASS"]
    burst_acks = 0
    for r in range(20):
        for d in range(20):
            reads = b"".join(
                M.MAVLink_param_request_read_message(link.v.sysid, 1, names[(d + k) % len(names)], -1).pack(m.mav)
                for k in range(40))
            port.sendto(reads, dest)
        heartbeat_1hz()
        m.mav.command_long_send(link.v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        if link.recv("COMMAND_ACK", 3, cond=lambda a: a.command == M.MAV_CMD_REQUEST_MESSAGE):
            burst_acks += 1

    stop = threading.Event()
    strangers = [Stranger(link) for _ in range(20)]

    def flood():
        lists = [
            s.pack(M.MAVLink_mission_request_list_message(link.v.sysid, 1, 0)) * 10
            + s.pack(M.MAVLink_param_request_list_message(link.v.sysid, 1)) * 10
            for s in strangers
        ]
        while not stop.is_set():
            for s, data in zip(strangers, lists):
                s.send(data)
            time.sleep(0.002)

    t = threading.Thread(target=flood, daemon=True)
    t.start()
    try:
        # A ground station keeps reading (sleeping would overflow its own socket with telemetry).
        link.pump(0.5)
        acks = acks_first = reads = 0
        rounds = 50
        for i in range(rounds):
            heartbeat_1hz()
            # As MAVSDK and QGC do, the ground station retransmits an unacknowledged command
            # (confirmation + 1); none may need it. Until the replies went to whoever asked, the
            # 20 senders' MISSION_COUNTs came here, filled this socket and cost round 0 its ACK
            # (reproduced in process: sitl/tests/udp_replies.rs).
            for confirmation in range(2):
                m.mav.command_long_send(link.v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, confirmation, 148, 0, 0, 0, 0, 0, 0)
                if link.recv("COMMAND_ACK", 1.5, cond=lambda a: a.command == M.MAV_CMD_REQUEST_MESSAGE):
                    acks += 1
                    acks_first += confirmation == 0
                    break
            name = names[i % len(names)].decode()
            m.mav.param_request_read_send(link.v.sysid, 1, name.encode(), -1)
            if link.recv("PARAM_VALUE", 1, cond=lambda p: p.param_id == name):
                reads += 1
    finally:
        stop.set()
        t.join()
    print(f"\nburst: {burst_acks}/20 ACKs; flood from 20 ports: ACKs {acks}/{rounds} ({100 * acks / rounds:.0f} %, "
          f"{acks_first} on the first try), reads {reads}/{rounds} ({100 * reads / rounds:.0f} %)")
    assert burst_acks == 20
    assert acks == rounds
    assert acks_first == rounds
    assert reads >= 0.9 * rounds


def test_param_set_with_an_unknown_type_is_answered(vehicle_factory):
    # Issue 11.6: param_type 0, 11 and 200 got no reply.
    link = Link(vehicle_factory())
    for ty, value in ((0, 3.0), (11, 3.5), (200, 4.0)):
        link.m.mav.param_set_send(link.v.sysid, 1, b"MIS_TAKEOFF_ALT", value, ty)
        pv = link.recv("PARAM_VALUE", 5, cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert pv is not None, f"type {ty}: no answer"
        assert abs(pv.param_value - value) < 1e-6


def test_mission_clear_all_from_another_system_is_denied(vehicle_factory):
    # Issue 11.6: MISSION_CLEAR_ALL was taken from any system id.
    link = Link(vehicle_factory())
    link.heartbeat()
    home = link.recv("HOME_POSITION", 20)
    item = M.MAVLink_mission_item_int_message(link.v.sysid, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                              M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                              home.latitude, home.longitude, 5.0, 0)
    assert upload_mission(link, [item])[0] == M.MAV_MISSION_ACCEPTED
    s = Stranger(link)
    s.send(s.pack(M.MAVLink_mission_clear_all_message(link.v.sysid, 1, 0)))
    ack = s.recv("MISSION_ACK", 5, cond=lambda a: a.target_system == STRANGER_SYSID)
    assert ack is not None and ack.type == M.MAV_MISSION_DENIED
    link.m.mav.mission_request_list_send(link.v.sysid, 1, 0)
    assert link.recv("MISSION_COUNT", 5).count == 1


def test_a_nan_takeoff_while_hovering_does_not_descend(vehicle_factory):
    # Issue 11.6: a NaN takeoff while hovering at 5 m descended to 2.5 m.
    link = Link(vehicle_factory())
    arm_and_take_off(link)
    nan = float("nan")
    # 5 m above home (an altitude below home is taken as above home).
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, 5.0) == M.MAV_RESULT_ACCEPTED
    wait_for(lambda: abs(link.altitude_m() - 5.0) < ALT_TOL_M, link.v.wall_seconds(30), "5 m")
    link.pump(link.v.wall_seconds(3))
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan) == M.MAV_RESULT_ACCEPTED
    lowest = 5.0
    end = time.monotonic() + link.v.wall_seconds(10)
    while time.monotonic() < end:
        alt = link.altitude_m()
        if alt is not None:
            lowest = min(lowest, alt)
    assert lowest > 5.0 - ALT_TOL_M, f"went down to {lowest:.2f} m"
