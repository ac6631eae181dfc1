"""MAVLink against pymavlink, an independent implementation.

- pymavlink plays UAV 0's PX4 for a gateway_node: it receives our HEARTBEAT and setpoints
  (pymavlink checks every CRC), answers the OFFBOARD and ARM commands, and its decoded NED
  setpoints equal the mission's ENU setpoints (the next positions of `glo episode --trace`,
  within float32 rounding); the stream rate is at least the configured one.
- pymavlink plays UAV 0's autopilot for the sim (`sim_node --vehicle-source mavlink`): the sim
  reports the UAV where its LOCAL_POSITION_NED says, read by Cyclone DDS, and refuses a NaN; and
  as PX4 it falls silent, and the gateway holds.
- pymavlink plays the companion computer for the sim node's stand-in PX4 (`sim_node
  --mavlink-vehicle`): OFFBOARD is refused before setpoints have streamed for 1 s, accepted
  after; garbage bytes, a truncated frame, an other-dialect message and a GLOBAL-frame setpoint
  are counted and refused, never a crash; with signing, unsigned and forged setpoints are
  refused and signed ones flown.
"""

import json
import math
import os
import random
import signal
import struct
import subprocess
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported, or it drops signing keys
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.join(ROOT, "target", "release")
STEPS = ["--set", "time.steps=60", "--set", "time.t_total_s=30"]  # dt stays 0.5 s
F32 = 1.2e-4  # float32 rounding of coordinates below 1000 m: 2^-24 * 1000 m = 6e-5 m


def node(name, *args, log=None):
    for exe in ("sim_node", "association_node", "gateway_node", "glo"):
        assert os.path.isfile(os.path.join(BIN, exe)), f"{exe} is not built: cargo build --release --workspace"
    env = dict(os.environ, NO_COLOR="1", RUST_LOG="info")
    env.pop("ROS_DOMAIN_ID", None)
    return subprocess.Popen([os.path.join(BIN, name), *args], env=env, stdout=subprocess.PIPE,
                            stderr=log or subprocess.DEVNULL, text=True)


def stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


def trace(tmp_path, *args):
    path = tmp_path / "trace.jsonl"
    subprocess.run([os.path.join(BIN, "glo"), "episode", "--trace", str(path), *args],
                   check=True, capture_output=True)
    lines = path.read_text().splitlines()
    return json.loads(lines[0]), [json.loads(line) for line in lines[1:]]


def test_pymavlink_as_px4_sees_our_heartbeat_handshake_and_setpoints(tmp_path):
    port = 14610
    common = ["--uavs", "1", "--eds", "30", "--seed", "41", *STEPS, "--domain-id", "130", "--loopback"]
    # The gateway and its PX4 first, so that the link is up before the mission runs; the sim is
    # not a MAVLink vehicle here, so the mission runs at DDS speed; the gateway sends each new
    # setpoint at once, besides streaming the latest.
    gw = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic",
              "--mavlink", f"udpin:127.0.0.1:{port}", "--autopilot", "px4", "--mavlink-rate-hz", "20")
    px4 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    px4.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                           mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mav.MAV_STATE_ACTIVE)
    time.sleep(0.3)
    sim = node("sim_node", *common, "--step-timeout-s", "30")
    assoc = node("association_node", *common)
    heartbeats, setpoints, commands, bad = [], [], [], 0
    try:
        t0 = time.monotonic()
        last_hb = t0 - 1
        deadline = t0 + 25
        sim_done_at = None
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now - last_hb >= 0.5:
                px4.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                       mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mav.MAV_STATE_ACTIVE)
                last_hb = now
            m = px4.recv_match(blocking=True, timeout=0.05)
            if sim_done_at is None and sim.poll() is not None:
                sim_done_at = time.monotonic()
            if sim_done_at is not None and time.monotonic() - sim_done_at > 2.0:
                break
            if m is None:
                continue
            kind = m.get_type()
            if kind == "BAD_DATA":
                bad += 1
            elif kind == "HEARTBEAT":
                heartbeats.append((m.get_srcSystem(), m.get_srcComponent(), m.type, m.autopilot))
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append((time.monotonic(), m.time_boot_ms, m.coordinate_frame, m.type_mask,
                                  m.x, m.y, m.z, m.target_system))
            elif kind == "COMMAND_LONG":
                commands.append((m.command, m.param1, m.param2))
                px4.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED)
        out, _ = sim.communicate(timeout=10)
    finally:
        stop(gw, assoc, sim)
    assert sim.returncode == 0
    assert bad == 0, "every frame we sent passes pymavlink's CRC check"
    assert heartbeats and all(h == (1, 191, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID)
                              for h in heartbeats)
    # The PX4 handshake: OFFBOARD (custom main mode 6), then arm; after > 1 s of setpoints.
    assert commands[:2] == [(mav.MAV_CMD_DO_SET_MODE, 1.0, 6.0), (mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)]
    assert all(s[2] == mav.MAV_FRAME_LOCAL_NED and s[3] == 2552 and s[7] == 1 for s in setpoints)
    # NED setpoints = the mission's ENU setpoints: the move's end point, the next position.
    header, steps = trace(tmp_path, "--policy", "heuristic", "--uavs", "1", "--eds", "30", "--seed", "41", *STEPS)
    start = steps[0]["uav"][0]
    origin = (start["x"], start["y"], 0.0)
    by_step = {}
    for s in setpoints:
        by_step.setdefault(s[1] // 500, s)
    assert sorted(by_step) == list(range(60)), sorted(by_step)
    for t in range(59):
        _, _, _, _, x, y, z, _ = by_step[t]
        nxt = steps[t + 1]["uav"][0]
        assert abs(origin[0] + y - nxt["x"]) <= F32 and abs(origin[1] + x - nxt["y"]) <= F32, t
        assert abs(-z - 150.0) <= F32
    # The stream's rate after the mission (the last setpoint keeps streaming): >= 20 Hz.
    tail = [s[0] for s in setpoints if s[0] >= sim_done_at + 0.5]
    rate = (len(tail) - 1) / (tail[-1] - tail[0])
    assert rate >= 19.5, rate
    assert json.loads(out)["steps"] == 60


def frame(msg, srcsys=1, srccomp=191, signing_key=None):
    m = mavutil.mavlink.MAVLink(None, srcSystem=srcsys, srcComponent=srccomp)
    m.robust_parsing = True
    if signing_key is not None:
        m.signing.secret_key = signing_key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = int((time.time() - 1420070400) * 100 * 1000)
    return msg.pack(m)


def companion_session(port, key=None, forge=False, garbage=False, seconds=3.0):
    """pymavlink as companion of the sim's vehicle 0; returns what it saw."""
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=191)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    acks, heartbeats, positions = [], [], []
    # Wait for the vehicle's heartbeat (it is udpout: it speaks first).
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end:
        m = c.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if m is not None:
            heartbeats.append((m.autopilot, m.custom_mode, m.base_mode, getattr(m, "_signed", False)))
            break
    assert heartbeats, "the stand-in vehicle sends HEARTBEAT"
    sock_send = c.write

    def sp(x, y, ms, frame_id=mav.MAV_FRAME_LOCAL_NED, mask=2552):
        return mav.MAVLink_set_position_target_local_ned_message(ms, 1, 1, frame_id, mask, x, y, -150.0,
                                                                 0, 0, 0, 0, 0, 0, 0, 0)
    if garbage:
        sock_send(bytes(random.Random(1).randrange(256) for _ in range(200)))
        good = frame(sp(0.0, 0.0, 0))
        sock_send(good[:-5])  # truncated
        other = bytearray(good)
        other[7:10] = struct.pack("<I", 0xEEEE)[:3]  # a message id outside the common dialect
        sock_send(bytes(other))
        # The crate's default message: frame GLOBAL, type_mask 1 (position ignored): refused.
        c.mav.send(sp(0.0, 0.0, 0, frame_id=mav.MAV_FRAME_GLOBAL, mask=1))
    if forge:
        sock_send(frame(sp(5.0, 5.0, 0)))  # unsigned
        sock_send(frame(sp(5.0, 5.0, 0), signing_key=bytes(32)))  # wrong key
    # OFFBOARD too early: refused. Then stream > 1 s at 20 Hz, OFFBOARD and arm: accepted.
    c.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    t0 = time.monotonic()
    sent_mode = armed = False
    while time.monotonic() - t0 < seconds:
        c.mav.send(sp(0.0, 0.0, 0))  # step 0: hover at the origin (the start position)
        m = c.recv_match(blocking=True, timeout=0.05)
        if m is not None:
            if m.get_type() == "COMMAND_ACK":
                acks.append((m.command, m.result))
            elif m.get_type() == "LOCAL_POSITION_NED":
                positions.append((m.time_boot_ms, m.x, m.y, m.z))
            elif m.get_type() == "HEARTBEAT":
                heartbeats.append((m.autopilot, m.custom_mode, m.base_mode, getattr(m, "_signed", False)))
        if time.monotonic() - t0 > 1.3 and not sent_mode:
            c.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            sent_mode = True
        if sent_mode and not armed and any(a == (mav.MAV_CMD_DO_SET_MODE, 0) for a in acks):
            c.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            armed = True
    c.close()
    return acks, heartbeats, positions


def run_vehicle(tmp_path, port, domain, extra, **session):
    log = open(tmp_path / "sim.log", "w")
    common = ["--uavs", "1", "--eds", "30", "--seed", "7", *STEPS, "--domain-id", str(domain), "--loopback"]
    sim = node("sim_node", *common, "--step-timeout-s", "6", "--mavlink-vehicle",
               f"udpout:127.0.0.1:{port}", *extra, log=log)
    assoc = node("association_node", *common)
    lora = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic")  # LoRa config over DDS
    try:
        seen = companion_session(port, **session)
        sim.wait(timeout=15)
    finally:
        stop(lora, assoc, sim)
        log.close()
    return seen, (tmp_path / "sim.log").read_text()


def test_the_stand_in_px4_handshakes_and_counts_what_it_refuses(tmp_path):
    (acks, heartbeats, positions), log = run_vehicle(tmp_path, 14620, 131, [], garbage=True)
    assert heartbeats[0][0] == mav.MAV_AUTOPILOT_PX4
    assert acks[0] == (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_TEMPORARILY_REJECTED), acks
    assert (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED) in acks
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED) in acks
    assert any(h[1] == 6 << 16 and h[2] & mav.MAV_MODE_FLAG_SAFETY_ARMED for h in heartbeats), heartbeats
    # The hover setpoint was flown: step 1's reported position is the start, at H.
    assert (500, 0.0, 0.0, -150.0) in positions, positions
    assert "refused a setpoint: frame must be MAV_FRAME_LOCAL_NED" in log
    totals = [line for line in log.splitlines() if "MAVLink link totals" in line][-1]
    fields = dict(kv.split("=") for kv in totals.split() if "=" in kv and kv.split("=")[0].isidentifier())
    assert int(fields["garbage_bytes"]) > 0 and int(fields["truncated"]) >= 1, totals
    assert int(fields["unknown_message"]) >= 1, totals


def test_signing_refuses_unsigned_and_forged_setpoints(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text("glo test passphrase\n")
    import hashlib
    key = hashlib.sha256(b"glo test passphrase").digest()
    (acks, heartbeats, positions), log = run_vehicle(
        tmp_path, 14630, 132, ["--mavlink-signing-key", str(key_file)], key=key, forge=True)
    assert all(h[3] for h in heartbeats), "the vehicle signs what it sends"
    assert (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED) in acks
    assert (500, 0.0, 0.0, -150.0) in positions, "signed setpoints are flown"
    totals = [line for line in log.splitlines() if "MAVLink link totals" in line][-1]
    fields = dict(kv.split("=") for kv in totals.split() if "=" in kv and kv.split("=")[0].isidentifier())
    assert int(fields["unsigned"]) >= 1 and int(fields["bad_signature"]) >= 1, totals


def test_the_ardupilot_handshake_retries_and_gives_up_clearly(tmp_path):
    port = 14640
    common = ["--uavs", "1", "--eds", "30", "--seed", "7", *STEPS, "--domain-id", "133", "--loopback"]
    srv = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=1, source_component=1)
    log = open(tmp_path / "gw.log", "w")
    sim = node("sim_node", *common, "--step-timeout-s", "30")
    assoc = node("association_node", *common)
    gw = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic",
              "--mavlink", f"tcpout:127.0.0.1:{port}", "--autopilot", "ardupilot", log=log)
    commands = []
    try:
        t_end = time.monotonic() + 12
        last_hb = 0.0
        rejected = 0
        while time.monotonic() < t_end and gw.poll() is None:
            if time.monotonic() - last_hb > 0.5:
                srv.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                       mav.MAV_STATE_STANDBY)
                last_hb = time.monotonic()
            m = srv.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.05)
            if m is None:
                continue
            commands.append((m.command, m.param1, m.param2, m.param7))
            if m.command == mav.MAV_CMD_DO_SET_MODE and rejected < 1:
                rejected += 1
                srv.mav.command_ack_send(m.command, mav.MAV_RESULT_TEMPORARILY_REJECTED)
            elif m.command == mav.MAV_CMD_NAV_TAKEOFF:
                pass  # never acknowledged: the gateway must give up after its bounded retries
            else:
                srv.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED)
        gw.wait(timeout=15)
    finally:
        stop(gw, assoc, sim)
        log.close()
        srv.close()
    kinds = [c[0] for c in commands]
    # GUIDED (4) twice (refused once), arm, then take-off to H = 150 m, tried exactly 5 times.
    assert kinds[:3] == [mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_COMPONENT_ARM_DISARM], commands
    assert commands[0][2] == 4.0 and commands[2][1] == 1.0
    takeoffs = [c for c in commands if c[0] == mav.MAV_CMD_NAV_TAKEOFF]
    assert len(takeoffs) == 5 and all(c[3] == 150.0 for c in takeoffs), commands
    err = (tmp_path / "gw.log").read_text()
    assert gw.returncode == 1, err
    assert "no accepted COMMAND_ACK to NAV_TAKEOFF after 5 tries" in err, err


def test_with_pose_source_mavlink_the_gateway_flies_from_the_autopilots_position(tmp_path):
    # The autopilot reports its UAV 60 m north of where the sim has it: the gateway's setpoints
    # start from the autopilot's position (within one move of it), not from /uav0/pose.
    port = 14660
    common = ["--uavs", "1", "--eds", "30", "--seed", "41", *STEPS, "--domain-id", "134", "--loopback"]
    gw = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic", "--pose-source", "mavlink",
              "--mavlink", f"udpin:127.0.0.1:{port}", "--autopilot", "px4")
    px4 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    offset_north = 60.0
    setpoints = []
    for _ in range(10):
        px4.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, mav.MAV_STATE_ACTIVE)
        px4.mav.local_position_ned_send(0, offset_north, 0.0, -150.0, 0, 0, 0)
        time.sleep(0.03)
    sim = node("sim_node", *common, "--step-timeout-s", "30")
    assoc = node("association_node", *common)
    try:
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and sim.poll() is None:
            px4.mav.local_position_ned_send(0, offset_north, 0.0, -150.0, 0, 0, 0)
            m = px4.recv_match(blocking=True, timeout=0.02)
            if m is not None and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append((m.time_boot_ms, m.x, m.y))
            elif m is not None and m.get_type() == "COMMAND_LONG":
                px4.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED)
    finally:
        stop(gw, assoc, sim)
    assert setpoints
    step = 30.0 * 0.5 + 1e-3  # the longest move: S_max dt
    for ms, x, y in setpoints:
        assert abs(x - offset_north) <= step and abs(y) <= step, (ms, x, y)


def test_the_gateway_holds_when_the_autopilot_stops_reporting_its_position(tmp_path):
    # pymavlink's PX4 reports its vehicle 5 m north of its origin. After the mission (the link
    # keeps streaming the last setpoint) it falls silent: within a second the stream holds at
    # the last known position, and the gateway logs it; when positions come again it streams the
    # policy's setpoint again.
    port = 14670
    common = ["--uavs", "1", "--eds", "30", "--seed", "41", *STEPS, "--domain-id", "135", "--loopback"]
    log = open(tmp_path / "gateway.err", "w")
    gw = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic",
              "--mavlink", f"udpin:127.0.0.1:{port}", "--autopilot", "px4", "--mavlink-rate-hz", "20", log=log)
    px4 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    sim = assoc = None
    setpoints = []

    def pump(seconds, report):
        t_end = time.monotonic() + seconds
        next_report = 0.0
        while time.monotonic() < t_end:
            now = time.monotonic()
            if now >= next_report:
                px4.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, mav.MAV_STATE_ACTIVE)
                if report:
                    px4.mav.local_position_ned_send(0, 5.0, 0.0, -150.0, 0, 0, 0)
                next_report = now + 0.05
            m = px4.recv_match(blocking=True, timeout=0.01)
            if m is not None and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                setpoints.append((time.monotonic(), m.x, m.y, m.z))
            elif m is not None and m.get_type() == "COMMAND_LONG":
                px4.mav.command_ack_send(m.command, mav.MAV_RESULT_ACCEPTED)

    try:
        pump(0.5, True)
        sim = node("sim_node", *common, "--step-timeout-s", "30")
        assoc = node("association_node", *common)
        t0 = time.monotonic()
        while sim.poll() is None:
            assert time.monotonic() - t0 < 30, "the mission did not end"
            pump(0.1, True)
        pump(1.0, True)
        last_policy = setpoints[-1][1:]
        silent_from = time.monotonic()
        pump(2.0, False)
        back_at = time.monotonic()
        pump(1.0, True)
    finally:
        stop(*(p for p in (gw, assoc, sim) if p is not None))
        log.close()
    assert sim.returncode == 0
    assert math.hypot(last_policy[0] - 5.0, last_policy[1]) > 50.0, last_policy
    early = [s for s in setpoints if silent_from <= s[0] < silent_from + 0.9]
    held = [s for s in setpoints if silent_from + 1.15 <= s[0] < back_at]
    resumed = [s for s in setpoints if s[0] >= back_at + 0.3]
    assert early and all(s[1:] == last_policy for s in early)
    assert held and all(s[1:] == (5.0, 0.0, last_policy[2]) for s in held), held[:3]
    assert resumed and all(s[1:] == last_policy for s in resumed)
    assert "holding at the last known position" in (tmp_path / "gateway.err").read_text()


def test_the_sim_takes_the_uavs_position_from_pymavlinks_local_position_ned(tmp_path, monkeypatch):
    # pymavlink is UAV 0's autopilot: it sends LOCAL_POSITION_NED (system 1) to the sim's
    # position link, 20 m north and 10 m east of the UAV's start, then once a NaN. The sim
    # (`--vehicle-source mavlink`, real time) reports the UAV there on /uav0/pose (read by
    # Cyclone DDS) and refuses the NaN.
    from test_dds_interop import CYCLONEDDS_URI, Inbox, step_of
    import ros2_idl as idl
    monkeypatch.setenv("CYCLONEDDS_URI", CYCLONEDDS_URI)
    from cyclonedds.domain import DomainParticipant
    port, domain = 14680, 136
    steps = ["--set", "time.steps=20", "--set", "time.t_total_s=10"]
    common = ["--uavs", "1", "--eds", "30", "--seed", "41", *steps, "--domain-id", str(domain), "--loopback"]
    dp = DomainParticipant(domain)
    pose = Inbox(dp, "rt/uav0/pose", idl.PoseStamped)
    px4 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    sim = node("sim_node", *common, "--vehicle-source", "mavlink", "--vehicle-url", f"udpin:127.0.0.1:{port}")
    assoc = node("association_node", *common)
    gw = node("gateway_node", *common, "--uav", "0", "--policy", "heuristic")
    try:
        t0 = time.monotonic()
        sent_nan = False
        while sim.poll() is None:
            assert time.monotonic() - t0 < 40, "the mission did not end"
            if not sent_nan and time.monotonic() - t0 > 5:
                px4.mav.local_position_ned_send(0, float("nan"), 10.0, -150.0, 0, 0, 0)
                sent_nan = True
            px4.mav.local_position_ned_send(int((time.monotonic() - t0) * 1000), 20.0, 10.0, -150.0, 0, 0, 0)
            pose.poll()
            time.sleep(0.05)
        out, _ = sim.communicate(timeout=10)
        pose.poll()
    finally:
        stop(gw, assoc, sim)
        dp.__del__()
    assert sim.returncode == 0
    summary = json.loads(out)
    assert summary["vehicles"]["source"] == "mavlink" and summary["vehicles"]["refused_reports"] == [1], summary
    start = next(p for p in pose.samples if step_of(p.header) == 0).pose.position
    later = [(p.pose.position.x - start.x, p.pose.position.y - start.y) for p in pose.samples
             if step_of(p.header) >= 4]
    assert later and all(d == (10.0, 20.0) for d in later), later[:5]
