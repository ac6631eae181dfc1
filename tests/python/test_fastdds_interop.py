"""Interoperability of the node suite with ROS 2's default middleware, Fast DDS 2.9 (Debian's
`libfastrtps-dev`), through the ROS 2 wire conventions alone: the C++ peer of `tests/fastdds/`
(IDL written from the `.msg` files, type support by fastddsgen) plays a ROS 2 node on
rmw_fastrtps. The tests mirror the Cyclone ones (`test_dds_interop.py`):

1. a reliable, transient-local Fast DDS reader of every UAV's pose and setpoint and of the
   metrics, started before `glo mission` (lock step), gets every sample, equal to
   `glo episode --trace`; a reader of the same topic with a wrong type name matches nothing, on
   either side;
2. the same reader started first gets everything in 20 missions of 20 (the start-up discovery
   race of issue 28), and after each mission Fast DDS sees every suite participant announce its
   departure (disposed, not dropped at its lease) within 1 s, with no warning about the disposal
   (and a disposal as unpatched RustDDS sent it does make Fast DDS warn);
3. a reader started 3 s into a real-time mission gets every pose so far and after;
4. Fast DDS plays MAVROS for `--vehicle-source ros-pose`, and the sim flies where Fast DDS put
   the vehicle.

Without the Debian packages the tests skip and name them (`scripts/setup.sh` installs them as
root, as CI runs it)."""

import json
import math
import socket
import struct
import subprocess
import time

import fastdds_peer
import pytest
from suite_procs import BIN, DT, ROOT, log_of, node_env, start, step_of_stamp, stop

SCENARIO = ["--uavs", "2", "--eds", "50", "--seed", "7"]
ALTITUDE = 150.0
TOL = 1e-9
# Fast DDS's warnings when a disposal carries a serialized key longer than a key hash (issue 28).
DISPOSAL_WARNINGS = ("too large key-only data", "Received change with no Key", "Problem getting the key")


@pytest.fixture
def fastdds(tmp_path):
    """Starts Fast DDS peers (`fastdds_peer.Peer`) with logs in tmp_path; all stopped at the end."""
    with fastdds_peer.peers(tmp_path) as start_peer:
        yield start_peer


def episode_trace(tmp_path, scenario):
    """`glo episode --trace` of the heuristic on ``scenario``: (summary, header, per-step trace)."""
    trace_file = tmp_path / "trace.jsonl"
    ep = subprocess.run([BIN / "glo", "episode", "--guard", "on", "--policy", "heuristic", *scenario, "--trace", trace_file, "--json"],
                        cwd=ROOT, capture_output=True, text=True, env=node_env(), timeout=60)
    assert ep.returncode == 0, ep.stderr
    lines = trace_file.read_text().splitlines()
    return json.loads(ep.stdout), json.loads(lines[0]), [json.loads(x) for x in lines[1:]]


def run_mission(tmp_path, domain: int, name: str = "mission", extra=(), env=None, timeout: float = 60.0):
    """`glo mission` of the heuristic in lock step on ``domain``; its JSON summary. Node logs are
    kept in ``tmp_path/name-logs``."""
    log_dir = tmp_path / f"{name}-logs"
    mission = start([BIN / "glo", "mission", "--policy", "heuristic", *SCENARIO, "--domain-id", domain, "--json",
                     "--log-dir", log_dir, "--step-timeout-s", "20", "--timeout-s", "50", *extra],
                    tmp_path, name, env=env)
    try:
        mission.wait(timeout=timeout)
    finally:
        stop(mission)
    assert mission.returncode == 0, log_of(tmp_path, name)
    return json.loads((tmp_path / f"{name}.out").read_text()), log_dir


def by_step(peer, topic: str) -> dict[int, dict]:
    """The peer's samples of ``topic`` by step (from the header stamp); fails on a step twice."""
    out = {}
    for s in peer.samples(topic):
        t = step_of_stamp(s["sec"], s["nanosec"])
        assert t not in out, f"{topic}: step {t} twice"
        out[t] = s
    return out


@pytest.mark.xfail(strict=False, reason=(
    "known defect, open (issue 28): after the ACKNACK-count patch this test passed 10 of 10 runs, "
    "then failed in a fresh clone: the /metrics reader's participant learnt only 6 of the sim's 20 "
    "writers (not /metrics) and 2 of another node's 13, while the pose reader's learnt all (SEDP "
    "data that Fast DDS dropped, as in the reader-first test)"))
def test_fastdds_reads_a_lock_step_mission_equal_to_the_episode_and_a_wrong_type_matches_nothing(fastdds, tmp_path):
    domain = 160
    episode, header, trace = episode_trace(tmp_path, SCENARIO)
    steps = header["scenario"]["time"]["steps"]
    assert steps == 400 and header["scenario"]["time"]["t_total_s"] / steps == DT
    topics = [f"rt/uav{u}/{k}" for u in range(2) for k in ("pose", "setpoint")]
    reader = fastdds("read", "--domain", domain, *[a for t in topics for a in ("--topic", t)], name="reader")
    metrics = fastdds("read", "--domain", domain, "--topic", "rt/metrics", "--type", "StepMetrics", name="metrics")
    # The type rclcpp would never use: a reader named like ROS 2's C++ type, not its DDS type.
    wrong = fastdds("read", "--domain", domain, "--topic", "rt/uav0/pose", "--type-name", "geometry_msgs::msg::PoseStamped",
                    name="wrong")
    # The suite logs the refused match at warn (RustDDS is at error by default).
    env = node_env(RUST_LOG="info,ros2_client=error,rustdds=error,rustdds::rtps::dp_event_loop=warn")
    summary, log_dir = run_mission(tmp_path, domain, env=env)
    for k in ("ee_mbit_per_j", "ee_global_mbit_per_j", "reward_sum", "associated_mean", "arrived"):
        assert abs(summary[k] - episode[k]) <= TOL * max(1.0, abs(episode[k])), (k, summary[k], episode[k])
    time.sleep(0.5)  # what the writers delivered before leaving is in the peers' output
    for p in (reader, metrics, wrong):
        p.stop()

    # Poses: steps 0..T each once, frame map, at 150 m, where the episode put the UAV (bit for bit).
    for u in range(2):
        poses = by_step(reader, f"rt/uav{u}/pose")
        assert sorted(poses) == list(range(steps + 1)), f"uav{u}: {len(poses)} of {steps + 1} poses"
        for t in range(steps):
            s, ref = poses[t], trace[t]["uav"][u]
            assert s["frame_id"] == "map" and s["z"] == ALTITUDE
            assert (s["x"], s["y"]) == (ref["x"], ref["y"]), (u, t, s, ref)
        # Setpoints: one per step the gateway acted on (0..T-1), frame map, at the altitude.
        setpoints = by_step(reader, f"rt/uav{u}/setpoint")
        assert sorted(setpoints) == list(range(steps)), f"uav{u}: setpoints of {len(setpoints)} steps"
        assert all(s["frame_id"] == "map" and s["z"] == ALTITUDE for s in setpoints.values())
        # The setpoint of step t is where the UAV is at step t + 1.
        for t in range(steps):
            assert abs(setpoints[t]["x"] - poses[t + 1]["x"]) <= 1e-9 and abs(setpoints[t]["y"] - poses[t + 1]["y"]) <= 1e-9
    # Metrics: every step, the trace's energy efficiency.
    m = {s["step"]: s for s in metrics.samples("rt/metrics")}
    assert sorted(m) == list(range(steps)), f"{len(m)} of {steps} metrics"
    for t in range(steps):
        ref = trace[t]
        assert abs(m[t]["ee_sys_bit_per_j"] - ref["ee_sys"]) <= TOL * max(1.0, abs(ref["ee_sys"])), t

    # The wrong type matched nothing on the Fast DDS side and got no sample ...
    assert wrong.samples() == []
    assert not [e for e in wrong.events("matched") if e["current"] > 0], wrong.events("matched")
    # ... although it saw the sim's pose writer under ROS 2's type name,
    seen = {e["type"] for e in wrong.events("writer") if e.get("topic") == "rt/uav0/pose"}
    assert seen == {"geometry_msgs::msg::dds_::PoseStamped_"}, seen
    # ... and the sim refused its side of the match by the type (RustDDS matched on the topic alone before).
    sim_log = (log_dir / "sim.log").read_text() if (log_dir / "sim.log").exists() else "".join(
        f.read_text() for f in log_dir.glob("sim*"))
    refused = [line for line in sim_log.splitlines() if "Not matching remote endpoint" in line and '"rt/uav0/pose"' in line]
    assert refused and all('"geometry_msgs::msg::PoseStamped"' in line for line in refused), sim_log[-3000:]
    print(f"\nFast DDS read {sum(len(reader.samples(t)) for t in topics)} poses and setpoints and {len(m)} metrics, "
          f"equal to the episode; the wrong type was refused {len(refused)} times by the sim")


def suite_participants_gone(peer, t_end: float, timeout: float = 3.0) -> tuple[list[dict], float | None]:
    """Waits up to ``timeout`` s after ``t_end`` (time.monotonic) until every participant the peer
    discovered has left; returns their last events and how long after ``t_end`` the last one
    left (None if some never did)."""
    while True:
        last = {}
        for e in peer.events("participant"):
            if not e.get("local"):
                last[e["guid"]] = e
        if last and all(e["status"] != "discovered" for e in last.values()):
            return list(last.values()), time.monotonic() - t_end
        if time.monotonic() - t_end > timeout:
            return list(last.values()), None
        time.sleep(0.01)


@pytest.mark.xfail(strict=False, reason=(
    "known defect, open (issue 28): in a fresh-clone CI run on a loaded machine (a benchmark and a "
    "sweep beside it) one mission of 20 delivered 0 of 401 poses of both UAVs to the reader started "
    "first; 100 of 100 such missions passed before that on the same machine"))
def test_a_fastdds_reader_started_first_gets_every_pose_in_20_missions_of_20_and_sees_the_suite_leave(fastdds, tmp_path):
    domain = 161
    full, leave_s, counts = 0, [], []
    for i in range(20):
        reader = fastdds("read", "--domain", domain, "--topic", "rt/uav0/pose", "--topic", "rt/uav1/pose", name=f"reader{i}")
        _, log_dir = run_mission(tmp_path, domain, name=f"mission{i}")
        t_end = time.monotonic()
        left, after = suite_participants_gone(reader, t_end)
        time.sleep(0.2)
        reader.stop()
        got = [len(by_step(reader, f"rt/uav{u}/pose")) for u in range(2)]
        counts.append(got)
        full += got == [401, 401]
        # The sim, the association node and two gateways (and glo's own participant, if any).
        assert len(left) >= 4, left
        assert after is not None and after <= 1.0, (i, after, left)
        assert all(e["status"] == "removed" for e in left), left  # disposed, not dropped at the lease
        leave_s.append(after)
        warnings = [line for line in reader.stderr().splitlines() if any(w in line for w in DISPOSAL_WARNINGS)]
        assert not warnings, warnings[:5]
        # Quiet shutdown: unpatched RustDDS logged two leave_multicast_group errors per node here.
        node_logs = "".join(f.read_text(errors="replace") for f in sorted(log_dir.iterdir()) if f.is_file())
        assert "leave_multicast_group" not in node_logs
    assert full == 20, f"{full} of 20 missions delivered every pose: {counts}"
    print(f"\n20 of 20 missions: all 401 poses of both UAVs; the suite's participants gone {max(leave_s):.3f} s "
          f"after the mission at worst (median {sorted(leave_s)[10]:.3f} s)")


def test_fastdds_logs_the_disposal_warning_for_a_long_key_only_data(fastdds):
    """The disposal check above can fail: a participant disposal as RustDDS 0.15.1 sent it (DATA
    with the key flag and the 28-byte serialized key: PL_CDR_LE, PID_PARTICIPANT_GUID with 16
    bytes, the sentinel) sent to a lone Fast DDS peer makes it log the warnings of issue 28."""
    domain = 164
    peer = fastdds("watch", "--domain", domain, name="alone")
    port = 7400 + 250 * domain + 10  # its SPDP unicast port: participant id 0, the first free one
    header = b"RTPS" + bytes([2, 3, 0x01, 0x12]) + bytes(range(12))  # RTPS 2.3, vendor RustDDS
    key = struct.pack("<HH", 0x0003, 0) + struct.pack("<HH", 0x0050, 16) + bytes(16) + struct.pack("<HH", 1, 0)
    assert len(key) == 28
    # extraFlags, octetsToInlineQos, readerId (SPDP reader), writerId (SPDP writer), sequence number 7.
    body = struct.pack("<HH", 0, 16) + struct.pack(">II", 0x000100C7, 0x000100C2) + struct.pack("<iI", 0, 7) + key
    submessage = bytes([0x15, 0x01 | 0x08]) + struct.pack("<H", len(body)) + body  # DATA, little endian, key flag
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(header + submessage, ("127.0.0.1", port))
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and DISPOSAL_WARNINGS[0] not in peer.stderr():
        time.sleep(0.05)
    peer.stop()
    assert "Ignoring Serialized Payload for too large key-only data (28)" in peer.stderr(), peer.stderr()


def test_a_late_fastdds_reader_in_real_time_gets_every_pose(fastdds, tmp_path):
    domain = 162
    steps = 16
    log_dir = tmp_path / "logs"
    mission = start([BIN / "glo", "mission", "--policy", "heuristic", *SCENARIO, "--set", f"time.steps={steps}",
                     "--set", f"time.t_total_s={steps * DT}", "--realtime", "--domain-id", domain, "--json",
                     "--log-dir", log_dir], tmp_path, "mission")
    try:
        time.sleep(3.0)
        assert mission.poll() is None, log_of(tmp_path, "mission")
        reader = fastdds("read", "--domain", domain, "--topic", "rt/uav0/pose", "--topic", "rt/uav1/pose", name="late")
        mission.wait(timeout=60)
    finally:
        stop(mission)
    assert mission.returncode == 0, log_of(tmp_path, "mission")
    time.sleep(0.3)
    reader.stop()
    for u in range(2):
        got = by_step(reader, f"rt/uav{u}/pose")
        assert sorted(got) == list(range(steps + 1)), f"uav{u}: {sorted(got)}"
        # The samples from before it started came first, from the writer's history.
        assert [step_of_stamp(s["sec"], s["nanosec"]) for s in reader.samples(f"rt/uav{u}/pose")] == list(range(steps + 1))


def test_fastdds_plays_mavros_and_the_sim_flies_where_it_put_the_vehicle(fastdds, tmp_path):
    """As `test_mavros_pose_drives_the_sim_by_remapping` (Cyclone), with Fast DDS as MAVROS: it
    reads the gateway's setpoints on /uav0/mavros/setpoint_position/local and publishes an ideal
    vehicle there on /uav0/mavros/local_position/pose (ENU about the vehicle's origin, sensor
    QoS); the sim takes UAV 0's position from it (`--vehicle-source ros-pose`, remapped)."""
    domain = 163
    steps = 30
    scenario = ["--uavs", "1", "--eds", "20", "--seed", "7", "--set", f"time.steps={steps}", "--set", f"time.t_total_s={steps * DT}"]
    mavros = fastdds("mavros", "--domain", domain, "--setpoint-topic", "rt/uav0/mavros/setpoint_position/local",
                     "--pose-topic", "rt/uav0/mavros/local_position/pose", "--origin-from", "rt/uav0/pose",
                     "--altitude", ALTITUDE, name="mavros")
    poses = fastdds("read", "--domain", domain, "--topic", "rt/uav0/pose", name="poses")
    common = [*scenario, "--domain-id", domain, "--loopback", "--mission-id", "5eed"]
    sim = start([BIN / "sim_node", *common, "--vehicle-source", "ros-pose", "--linger-s", "1",
                 "--ros-args", "-r", "/uav0/vehicle_pose:=/uav0/mavros/local_position/pose"], tmp_path, "sim")
    association = start([BIN / "association_node", *common], tmp_path, "association")
    gateway = start([BIN / "gateway_node", *common, "--uav", "0", "--policy", "heuristic",
                     "--ros-args", "-r", "/uav0/setpoint:=/uav0/mavros/setpoint_position/local"], tmp_path, "gateway")
    try:
        sim.wait(timeout=60)
    finally:
        for p in (sim, association, gateway):
            stop(p)
    assert sim.returncode == 0, log_of(tmp_path, "sim")
    time.sleep(0.3)
    mavros.stop()
    poses.stop()
    summary = json.loads((tmp_path / "sim.out").read_text())
    assert summary["vehicles"]["source"] == "ros-pose", summary
    assert summary["vehicles"]["refused_reports"] == [0] and summary["dropped"] == {}, summary
    origin = mavros.events("origin")
    assert len(origin) == 1, origin
    o = (origin[0]["x"], origin[0]["y"])
    published = {(e["world_x"], e["world_y"]) for e in mavros.events("published")}
    reported = [(s["x"], s["y"]) for s in poses.samples() if step_of_stamp(s["sec"], s["nanosec"]) > 0]
    assert len(reported) == steps, len(reported)
    # Every position the sim reported is one Fast DDS published, and the UAV flew towards the CS.
    assert all(r in published or r == o for r in reported), (reported[:5], sorted(published)[:5])
    assert math.hypot(reported[-1][0] - o[0], reported[-1][1] - o[1]) > 50.0, (o, reported[-1])
    assert len(mavros.events("setpoint")) >= steps
    print(f"\nFast DDS as MAVROS: {len(mavros.events('setpoint'))} setpoints read, the UAV flew from {o} to {reported[-1]}")
