"""MAVLink 2 signing against the real plumb-sitl with pymavlink's own signing (``setup_signing``).

Signing on (``--signing-key FILE``): 1,000 unsigned, 1,000 forged, 1,000 replayed and 1,000
stale-timestamp commands refused and counted (the vehicle's SIGN_REJ_* counters read exactly
those numbers); 1,000 properly signed ones accepted. MAV_SIGN_CFG changes the policy without a
restart, and only over a signed link; the key set by SETUP_SIGNING survives a restart through the
key store file. Figures are printed; run with ``-s`` to see them.
"""

import struct
import time

from test_pymavlink import M, Link

KEY = bytes(range(32))
N = 1000
BATCH = 10
BATCH_WAIT_S = 3.0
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
    # Each batch waits for its own ACKs (up to BATCH_WAIT_S) before the next is sent: a vehicle
    # stalled by a loaded machine must not get two batches in one tick, where the sender's reply
    # share (REPLY_QUOTA_BYTES, ~14 signed ACKs) would drop the excess by design.
    for i in range(0, len(frames), BATCH):
        batch = frames[i:i + BATCH]
        for f in batch:
            port.sendto(f, dest)
        want = got + len(batch)
        end = time.monotonic() + BATCH_WAIT_S
        while time.monotonic() < end and got < want:
            a = link.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
            if a is not None and a.command == UNKNOWN_CMD:
                got += 1
    # Stragglers.
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        a = link.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
        if a is not None and a.command == UNKNOWN_CMD:
            got += 1
    return got


def counters(link, want, timeout_s=10):
    """The vehicle's refusal counters (NAMED_VALUE_INT SIGN_REJ_U/S/R, 1 Hz): the newest values,
    once they equal `want` or after `timeout_s`."""
    got = {}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = link.m.recv_match(type="NAMED_VALUE_INT", blocking=True, timeout=0.2)
        if m is not None and m.name.startswith("SIGN_REJ_"):
            got[m.name] = m.value
            if got == want:
                break
    return got


def sign_cfg(link, value, timeout_s=5):
    """PARAM_SET MAV_SIGN_CFG (INT32, PX4's bytewise encoding); the value the vehicle then reports."""
    as_float = struct.unpack("<f", struct.pack("<i", value))[0]
    link.m.mav.param_set_send(link.v.sysid, 1, b"MAV_SIGN_CFG", as_float, M.MAV_PARAM_TYPE_INT32)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        pv = link.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if pv is not None and pv.param_id == "MAV_SIGN_CFG":
            return struct.unpack("<i", struct.pack("<f", pv.param_value))[0]
    return None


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


def signed_vehicle(vehicle_factory, tmp_path, store, **signing):
    """A vehicle started with ``--signing-key`` (KEY) and its key store at `store`, and a pymavlink
    link to it signing with KEY (link id 1): MAV_SIGN_CFG is 2."""
    keyfile = tmp_path / "signing.key"
    keyfile.write_text(KEY.hex() + "\n")
    v = vehicle_factory("--signing-key", str(keyfile), "--signing-store", str(store))
    link = Link(v)
    mav_target[0] = v.sysid
    link.m.setup_signing(KEY, sign_outgoing=True, link_id=1, **signing)
    return v, link


def test_signing_accepts_signed_commands_and_refuses_unsigned_forged_replayed_and_stale(vehicle_factory, tmp_path):
    # The vehicle signs what it sends; pymavlink verifies it from here on.
    _, link = signed_vehicle(vehicle_factory, tmp_path, tmp_path / "store")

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
    # Per reason: unsigned (and the one more), bad signature, replay or stale timestamp.
    want = {"SIGN_REJ_U": N + 1, "SIGN_REJ_S": N, "SIGN_REJ_R": 2 * N}
    per_reason = counters(link, want)
    print(f"\nsigning on: accepted of {N} each: {counts}; refused and counted: {refused}; counters {per_reason}")
    assert counts == {"unsigned": 0, "forged": 0, "signed": N, "replayed": 0, "stale": 0}
    assert refused == 4 * N
    assert per_reason == want
    # pymavlink checked every signed frame the vehicle sent.
    assert link.m.mav.signing.badsig_count == 0 and link.m.mav.signing.goodsig_count > 0


def test_without_a_key_unsigned_commands_work_as_before(vehicle_factory, tmp_path):
    link = Link(vehicle_factory("--signing-store", str(tmp_path / "empty.signing")))
    mav_target[0] = link.v.sysid
    frames = [command(None, i).pack(packer()) for i in range(100)]
    assert acks_for(link, frames) == 100


def test_mav_sign_cfg_changes_the_policy_without_a_restart_and_only_over_a_signed_link(vehicle_factory, tmp_path):
    # MAV_SIGN_CFG=2 from --signing-key; the API link (this one) is the trusted link of policy 1.
    # Under policy 1 the vehicle's replies on the trusted link come unsigned: take them.
    _, link = signed_vehicle(
        vehicle_factory, tmp_path, tmp_path / "store", allow_unsigned_callback=lambda mav, msg_id: True
    )
    n = 100

    def unsigned(base):
        return [command(None, base + i).pack(packer()) for i in range(n)]

    assert acks_for(link, unsigned(0), refused=True) == 0
    # Signed: to 1 (required except on the trusted link); unsigned frames now pass here.
    assert sign_cfg(link, 1) == 1
    got_1 = acks_for(link, unsigned(1000))
    # Unsigned, over the trusted link: the policy itself does not change.
    link.m.mav.signing.sign_outgoing = False
    assert sign_cfg(link, 0) == 1
    # Signed again: back to 2, unsigned refused again.
    link.m.mav.signing.sign_outgoing = True
    assert sign_cfg(link, 2) == 2
    got_2 = acks_for(link, unsigned(2000), refused=True)
    print(f"\nMAV_SIGN_CFG 1: {got_1}/{n} unsigned accepted on the trusted link; 2: {got_2}/{n}")
    assert (got_1, got_2) == (n, 0)


def test_the_key_set_by_setup_signing_survives_a_restart_through_the_key_store(vehicle_factory, tmp_path):
    store = tmp_path / "plumb.signing"
    new_key = bytes(range(100, 132))
    v, link = signed_vehicle(vehicle_factory, tmp_path, store)
    # SETUP_SIGNING signed with the current key: the new key goes to the store at once.
    ts = int((time.time() - 1420070400) * 1e5)
    link.m.mav.setup_signing_send(v.sysid, 1, new_key, ts)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not (store.exists() and store.read_bytes()[:32] == new_key):
        link.m.recv_match(blocking=True, timeout=0.05)
    assert store.exists() and store.read_bytes()[:32] == new_key, "SETUP_SIGNING's key not stored"
    out = v.stop()
    link.m.close()
    raw = store.read_bytes()
    assert len(raw) == 40 and struct.unpack("<Q", raw[32:])[0] >= ts
    # Restart from the store alone: signing on with the new key, the old one refused.
    v2 = vehicle_factory("--signing-store", str(store))
    link2 = Link(v2)
    mav_target[0] = v2.sysid
    link2.m.setup_signing(new_key, sign_outgoing=True, link_id=1)
    n = 100
    signed_new = [command(None, i).pack(packer(new_key, link_id=5)) for i in range(n)]
    signed_old = [command(None, i).pack(packer(KEY, link_id=6)) for i in range(n)]
    unsigned = [command(None, i).pack(packer()) for i in range(n)]
    got = {
        "new key": acks_for(link2, signed_new),
        "old key": acks_for(link2, signed_old, refused=True),
        "unsigned": acks_for(link2, unsigned, refused=True),
    }
    print(f"\nafter a restart from the key store, accepted of {n}: {got}")
    assert got == {"new key": n, "old key": 0, "unsigned": 0}, out + v2.stop()
    assert link2.m.mav.signing.badsig_count == 0 and link2.m.mav.signing.goodsig_count > 0
