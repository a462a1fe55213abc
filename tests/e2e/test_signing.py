"""MAVLink 2 signing against the real plumb-sitl with pymavlink's own signing (``setup_signing``).

Signing on (``--signing-key FILE``): 1,000 unsigned, 1,000 forged, 1,000 replayed and 1,000
stale-timestamp commands refused and counted; 1,000 properly signed ones accepted. Figures are
printed; run with ``-s`` to see them.
"""

import time

from test_pymavlink import M, Link

KEY = bytes(range(32))
N = 1000
BATCH = 10
UNKNOWN_CMD = 31000  # MAV_CMD_WAYPOINT_USER_1: answered UNSUPPORTED, changes nothing


def command(mav, seq):
    # param1 carries a sequence number so that no two frames are equal.
    return M.MAVLink_command_long_message(mav_target[0], 1, UNKNOWN_CMD, 0, float(seq), 0, 0, 0, 0, 0, 0)


mav_target = [0]


def packer(key=None, link_id=0, timestamp=None):
    mav = M.MAVLink(None, srcSystem=245, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = timestamp if timestamp is not None else int((time.time() - 1420070400) * 1e5)
    return mav


def acks_for(link, frames, refused=False):
    """Send `frames` from the GCS socket in batches; count the ACKs of UNKNOWN_CMD that come back.
    Frames expected `refused` are sent without waiting for each batch."""
    port, dest = link.m.port, ("127.0.0.1", 14580 + link.v.instance)
    got = 0
    if refused:
        for f in frames:
            port.sendto(f, dest)
            time.sleep(0.0005)
            while (a := link.m.recv_match(type="COMMAND_ACK", blocking=False)) is not None:
                got += a.command == UNKNOWN_CMD
        frames = []
    for i in range(0, len(frames), BATCH):
        for f in frames[i:i + BATCH]:
            port.sendto(f, dest)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            a = link.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
            if a is not None and a.command == UNKNOWN_CMD:
                got += 1
                if got % BATCH == 0:
                    break
    # Stragglers.
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        a = link.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
        if a is not None and a.command == UNKNOWN_CMD:
            got += 1
    return got


def refused_count(link, at_least, timeout_s=10):
    last = None
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        t = link.m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
        if t is not None and t.text.startswith("Signing:"):
            last = int(t.text.split()[1])
            if last >= at_least:
                return last
    return last


def test_signing_accepts_signed_commands_and_refuses_unsigned_forged_replayed_and_stale(vehicle_factory, tmp_path):
    keyfile = tmp_path / "signing.key"
    keyfile.write_text(KEY.hex() + "\n")
    v = vehicle_factory("--signing-key", str(keyfile))
    link = Link(v)
    mav_target[0] = v.sysid
    # The vehicle signs what it sends; pymavlink verifies it from here on.
    link.m.setup_signing(KEY, sign_outgoing=True, link_id=1)

    unsigned = [command(None, i).pack(packer()) for i in range(N)]
    forged = [command(None, i).pack(packer(bytes(32), link_id=2)) for i in range(N)]
    good_mav = packer(KEY, link_id=3)
    signed = [command(None, i).pack(good_mav) for i in range(N)]
    stale_mav = packer(KEY, link_id=4, timestamp=int((time.time() - 1420070400 - 120) * 1e5))
    stale = [command(None, i).pack(stale_mav) for i in range(N)]

    counts = {
        "unsigned": acks_for(link, unsigned, refused=True),
        "forged": acks_for(link, forged, refused=True),
        "signed": acks_for(link, signed),
        "replayed": acks_for(link, signed, refused=True),
        "stale": acks_for(link, stale, refused=True),
    }
    # One more unsigned frame, so that a fresh report (at most one a second) follows.
    link.m.port.sendto(unsigned[0], ("127.0.0.1", 14580 + link.v.instance))
    refused = refused_count(link, 4 * N + 1) - 1
    print(f"\nsigning on: accepted of {N} each: {counts}; refused and counted: {refused}")
    assert counts == {"unsigned": 0, "forged": 0, "signed": N, "replayed": 0, "stale": 0}
    assert refused == 4 * N
    # pymavlink checked every signed frame the vehicle sent.
    assert link.m.mav.signing.badsig_count == 0 and link.m.mav.signing.goodsig_count > 0


def test_without_a_key_unsigned_commands_work_as_before(vehicle_factory):
    link = Link(vehicle_factory())
    mav_target[0] = link.v.sysid
    frames = [command(None, i).pack(packer()) for i in range(100)]
    assert acks_for(link, frames) == 100
