"""Missions recorded as rosbag2 bags (MCAP), read back by two independent readers, replayed into
the suite, repaired after a crash, and drawn (issue 7: `glo mission --record`, `glo record`,
`glo replay`, `glo plot`).

1. A mission recorded with `glo mission --record` reads with rosbags (its rosbag2 reader and its
   CDR codec built from msgs/msg/*.msg): every topic of the topic graph with its type and QoS,
   every message decodes, the counts are the steps flown, and the UAV positions are bit for bit
   those of `glo episode --trace` of the same scenario and policy.
2. The same bag decodes with mcap-ros2-support, which builds its decoders from the schemas in the
   file alone (our ros2msg full definitions), to the same values.
3. A recorder killed (SIGKILL) mid-mission leaves a bag whose complete chunks read with the mcap
   stream reader; `glo record --reindex` makes it a complete bag that rosbags reads.
4. A bag written by rosbags' Writer (rosbags' own CDR encoding, metadata version 9) of a recorded
   mission's sim outputs, replayed by `glo replay` into a running association_node and two
   gateway_nodes, makes the gateways command exactly the recorded setpoints and LoRa
   configurations.
5. `glo plot` draws Fig. 6 from the bag and from the trace, the same pictures where both hold the
   same data.
6. Missing or corrupt bags are refused, naming the file and what is wrong.

DDS domains 170..189 are this file's."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release"
MSGS = ROOT / "msgs" / "msg"

U, V, SEED = 2, 50, 11
SCENARIO = ["--uavs", str(U), "--eds", str(V), "--seed", str(SEED)]
T, DT, ALTITUDE = 400, 0.5, 150.0
# The replay test flies a shorter mission (100 steps of 0.5 s) to stay fast.
SHORT = ["--set", "time.steps=100", "--set", "time.t_total_s=50"]


def glo(*args, check=True, timeout=120):
    r = subprocess.run([str(BIN / "glo"), *map(str, args)], cwd=ROOT, capture_output=True,
                       text=True, timeout=timeout, env=node_env())
    if check:
        assert r.returncode == 0, f"glo {' '.join(map(str, args))} failed:\n{r.stderr[-3000:]}"
    return r


def node_env():
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["NO_COLOR"] = "1"
    return env


def typestore():
    """rosbags' ROS 2 Jazzy types plus glo_msgs from the .msg files."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(MSGS.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"glo_msgs/msg/{f.stem}"))
    ts.register(types)
    return ts


def expected_topics(n_uavs):
    t = {
        "/clock": "rosgraph_msgs/msg/Clock",
        "/eds": "glo_msgs/msg/EdPositions",
        "/gains": "glo_msgs/msg/GainMatrix",
        "/association": "glo_msgs/msg/Association",
        "/metrics": "glo_msgs/msg/StepMetrics",
        "/heartbeat": "glo_msgs/msg/Heartbeat",
    }
    for u in range(n_uavs):
        t |= {
            f"/uav{u}/pose": "geometry_msgs/msg/PoseStamped",
            f"/uav{u}/neighbours": "geometry_msgs/msg/PoseArray",
            f"/uav{u}/status": "glo_msgs/msg/UavStatus",
            f"/uav{u}/associated_eds": "glo_msgs/msg/AssociatedEds",
            f"/uav{u}/setpoint": "geometry_msgs/msg/PoseStamped",
            f"/uav{u}/lora_config": "glo_msgs/msg/LoraConfig",
            f"/uav{u}/gateway_heartbeat": "glo_msgs/msg/Heartbeat",
            f"/uav{u}/vehicle_pose": "geometry_msgs/msg/PoseStamped",
        }
    return t


def stamp_s(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def read_all(bag, ts):
    """{topic: [(log_time_ns, decoded message)]} with rosbags."""
    out = {}
    with Reader(bag) as r:
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, ts.deserialize_cdr(raw, c.msgtype)))
    return out


def start(cmd, log: Path):
    f = open(log, "w")
    p = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, stdout=f, stderr=subprocess.STDOUT,
                         env=node_env())
    p.log = (f, log)
    return p


def stop(p, sig=signal.SIGINT, timeout=20):
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)
    p.log[0].close()
    return p.returncode


def wait_for(path: Path, proc, timeout=30):
    until = time.time() + timeout
    while not path.exists():
        assert proc.poll() is None, f"exited early:\n{proc.log[1].read_text()[-2000:]}"
        assert time.time() < until, f"{path} did not appear"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def binaries():
    missing = [n for n in ["glo", "sim_node", "association_node", "gateway_node"]
               if not (BIN / n).exists()]
    assert not missing, f"{missing} not in {BIN}: run `cargo build --release --workspace` first"


@pytest.fixture(scope="module")
def mission(binaries, tmp_path_factory):
    """One heuristic mission recorded with `glo mission --record`, and the same mission's
    summary and trace from `glo episode`."""
    d = tmp_path_factory.mktemp("mission")
    bag = d / "mission"
    t0 = time.time()
    m = glo("mission", *SCENARIO, "--policy", "heuristic", "--json", "--domain-id", 170,
            "--record", bag)
    wall = time.time() - t0
    trace = d / "trace.jsonl"
    e = glo("episode", *SCENARIO, "--guard", "on", "--policy", "heuristic", "--json", "--trace", trace)
    lines = trace.read_text().splitlines()
    return {
        "bag": bag,
        "mission": json.loads(m.stdout),
        "episode": json.loads(e.stdout),
        "header": json.loads(lines[0]),
        "steps": [json.loads(x) for x in lines[1:]],
        "trace": trace,
        "wall_s": wall,
    }


def test_recorded_mission_reads_with_rosbags_and_equals_the_trace(mission):
    bag, steps = mission["bag"], mission["steps"]
    # The summaries agree to 1e-9 relative (as tests/cli_mission.rs checks; sums may differ in
    # the last bit); the recorded positions below are bit for bit the trace's.
    summary = dict(mission["mission"])
    # The mission's key is in every keyed sample of the bag (checked below); nothing was dropped.
    key = int(summary.pop("mission"), 16)
    assert summary.pop("dropped") == {}
    assert summary.pop("gateways")["events"] == []
    assert summary.pop("respawns") == []
    assert summary.keys() == mission["episode"].keys()
    for k, v in mission["episode"].items():
        if isinstance(v, str):
            assert summary[k] == v, k
        else:
            assert summary[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert len(steps) == T
    ts = typestore()
    with Reader(bag) as r:
        assert r.ros_distro == "jazzy"
        topics = {c.topic: c for c in r.connections}
        assert {t: c.msgtype for t, c in topics.items()} == expected_topics(U)
        for name, c in topics.items():
            # The schema: the type's .msg text first, then its dependencies.
            pkg, _, msg = c.msgtype.split("/")
            if pkg == "glo_msgs":
                top = c.msgdef.data.split("\n" + "=" * 80 + "\n")[0]
                assert top + "\n" == (MSGS / f"{msg}.msg").read_text() or top == (MSGS / f"{msg}.msg").read_text()
                assert "\nMSG: std_msgs/Header\n" in c.msgdef.data
            (q,) = c.ext.offered_qos_profiles
            if name == "/clock" or name.endswith("heartbeat"):
                assert (q.reliability, q.durability, q.depth) == (
                    QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 1)
            elif name == "/eds":
                assert (q.reliability, q.durability, q.depth) == (
                    QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)
            elif name.endswith("/vehicle_pose"):
                # Sensor QoS (rclcpp's SensorDataQoS, as MAVROS publishes local_position/pose).
                assert (q.reliability, q.durability, q.depth) == (
                    QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 5)
            else:
                # Step QoS: the history is bounded (64 steps; 8 for the U x V gains and the
                # association), not the whole mission of T + 1 = 401.
                depth = 8 if name in ("/gains", "/association") else 64
                assert (q.history, q.reliability, q.durability, q.depth) == (
                    QosHistory.KEEP_LAST, QosReliability.RELIABLE,
                    QosDurability.TRANSIENT_LOCAL, depth), name
    meta = (bag / "metadata.yaml").read_text()
    assert "version: 8\n" in meta and "storage_identifier: mcap" in meta

    got = read_all(bag, ts)
    counts = {t: len(v) for t, v in got.items()}
    # Every step topic: one message per step (poses, neighbours and statuses also at t = T, where the UAVs
    # ended); /eds once. /clock is best effort and volatile: it holds the clock samples sent
    # after the sim's writer matched the recorder, i.e. the steps from some k on.
    for t in expected_topics(U):
        # The heartbeat topics: every 100 ms while the mission ran (checked below).
        want = {"/eds": 1, "/clock": counts["/clock"]}.get(
            t, T + 1 if t.endswith(("/pose", "/neighbours", "/status")) else T)
        if t.endswith("heartbeat"):
            want = counts[t]
        if t.endswith("/vehicle_pose"):
            want = 0  # only a vehicle's ROS driver (MAVROS) publishes it; none flew this mission
        assert counts.get(t, 0) == want, t
    clocks = [m.clock.sec + m.clock.nanosec * 1e-9 for _, m in got["/clock"]]
    assert T <= len(clocks) <= T + 1
    assert clocks == [k * DT for k in range(T + 1 - len(clocks), T + 1)]

    # UAV positions equal the trace bit for bit; the pose at t = T is where the last move ended.
    for u in range(U):
        poses = [m for _, m in got[f"/uav{u}/pose"]]
        assert [stamp_s(p.header) for p in poses] == [k * DT for k in range(T + 1)]
        for k in range(T):
            p = poses[k].pose.position
            tu = steps[k]["uav"][u]
            assert (p.x, p.y, p.z) == (tu["x"], tu["y"], ALTITUDE), (u, k)
        lora = [m for _, m in got[f"/uav{u}/lora_config"]]
        assert [(m.step, m.spreading_factor, m.tx_power_dbm) for m in lora] == [
            (k, steps[k]["uav"][u]["sf"], steps[k]["uav"][u]["tp_dbm"]) for k in range(T)]
        status = [m for _, m in got[f"/uav{u}/status"]]
        assert [m.step for m in status] == list(range(T + 1))
        cells = [m for _, m in got[f"/uav{u}/associated_eds"]]
        assert [list(m.ed_ids) for m in cells] == [steps[k]["uav"][u]["associated"] for k in range(T)]
    metrics = [m for _, m in got["/metrics"]]
    assert [m.step for m in metrics] == list(range(T))
    assert [m.done for m in metrics] == [False] * (T - 1) + [True]
    for k in (0, T // 2, T - 1):
        assert metrics[k].ee_sys_bit_per_j == steps[k]["ee_sys"]
        assert list(metrics[k].reward) == steps[k]["reward"]
    (eds,) = [m for _, m in got["/eds"]]
    assert [[p.x, p.y] for p in eds.positions] == mission["header"]["eds"]
    gains = [m for _, m in got["/gains"]]
    assert [g.step for g in gains] == list(range(T))
    # The heartbeats of every node of the mission are in the bag, each node's counting up.
    beats = {}
    for topic in ["/heartbeat"] + [f"/uav{u}/gateway_heartbeat" for u in range(U)]:
        for _, m in got[topic]:
            beats.setdefault((m.node, m.uav), []).append(m.seq)
            # Gateway N beats on its own topic, the sim and the association node on /heartbeat.
            assert topic == ("/heartbeat" if m.uav < 0 else f"/uav{m.uav}/gateway_heartbeat"), (topic, m.node)
    assert set(beats) == {("sim", -1), ("association", -1)} | {("gateway", u) for u in range(U)}, beats
    assert all(s == sorted(s) for s in beats.values()), beats
    # Every keyed sample of the bag carries the mission's key (the summary's mission id).
    for t, msgs in got.items():
        for _, m in msgs:
            if hasattr(m, "mission"):
                assert m.mission == key, t
    assert all((g.n_uavs, g.n_eds, len(g.gain_db)) == (U, V, U * V) for g in gains)


def test_the_bag_decodes_with_mcap_ros2_support(mission):
    """mcap-ros2-support decodes from the file's own schemas (no .msg files given)."""
    bag = mission["bag"]
    (mcap_file,) = bag.glob("*.mcap")
    ts = typestore()
    ref = read_all(bag, ts)
    seen = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(len(v) for v in ref.values())
        assert len(summary.chunk_indexes) >= 1
        for sch in summary.schemas.values():
            assert sch.encoding == "ros2msg"
            text = sch.data.decode()
            # The full definition: its dependencies follow, each after 80 '=' and MSG: pkg/Name.
            if sch.name == "geometry_msgs/msg/PoseStamped":
                for dep in ("geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                            "std_msgs/Header", "builtin_interfaces/Time"):
                    assert f"{'=' * 80}\nMSG: {dep}\n" in text
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert "offered_qos_profiles" in ch.metadata
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert message.publish_time <= message.log_time
            seen.setdefault(channel.topic, []).append(decoded)
    assert {t: len(v) for t, v in seen.items()} == {t: len(v) for t, v in ref.items()}
    for u in range(U):
        a = [(m.pose.position.x, m.pose.position.y, m.pose.orientation.z, m.header.stamp.nanosec)
             for m in seen[f"/uav{u}/pose"]]
        b = [(m.pose.position.x, m.pose.position.y, m.pose.orientation.z, m.header.stamp.nanosec)
             for _, m in ref[f"/uav{u}/pose"]]
        assert a == b
    assert [list(m.gain_db) for m in seen["/gains"]] == [list(m.gain_db) for _, m in ref["/gains"]]
    assert [list(m.uav_of_ed) for m in seen["/association"]] == [
        list(m.uav_of_ed) for _, m in ref["/association"]]


def mcap_stream_messages(path):
    """Messages the mcap stream reader decodes before the file ends (it raises at a cut)."""
    out = []
    with open(path, "rb") as f:
        try:
            r = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in r.iter_decoded_messages(log_time_order=False):
                out.append((channel.topic, message.log_time, decoded))
        except Exception as e:  # noqa: BLE001 - the cut is where the file ends
            out.append(("<end>", type(e).__name__, str(e)))
    return out


def test_a_killed_recorder_leaves_a_readable_bag_that_reindex_completes(binaries, tmp_path):
    # A real-time mission of 40 steps of 0.1 s (4 s), recorded with chunks closed every 0.2 s;
    # the recorder is killed (SIGKILL) 2 s in.
    short = ["--set", "time.steps=40", "--set", "time.t_total_s=4"]
    bag = tmp_path / "killed"
    ready = tmp_path / "ready"
    rec = start([BIN / "glo", "record", bag, *SCENARIO, *short, "--domain-id", 172, "--loopback",
                 "--flush-interval-s", 0.2, "--ready-file", ready], tmp_path / "record.log")
    wait_for(ready, rec)
    mission = start([BIN / "glo", "mission", *SCENARIO, *short, "--policy", "heuristic",
                     "--realtime", "--json", "--domain-id", 172], tmp_path / "mission.log")
    time.sleep(2.0)
    assert mission.poll() is None, "the mission ended before the recorder was killed"
    stop(rec, signal.SIGKILL)
    assert mission.wait(timeout=30) == 0, (tmp_path / "mission.log").read_text()[-2000:]
    mission.log[0].close()
    assert not (bag / "metadata.yaml").exists()
    (mcap_file,) = bag.glob("*.mcap")
    # rosbags refuses the cut file (no footer); the mcap stream reader reads its chunks.
    with pytest.raises(Exception, match="magic"):
        with Reader(mcap_file):
            pass
    got = mcap_stream_messages(mcap_file)
    msgs = [m for m in got if m[0] != "<end>"]
    poses = [d for t, _, d in msgs if t == "/uav0/pose"]
    # About 2 s of 4: some steps, not all; each topic a prefix of the mission.
    assert 3 <= len(poses) < 41, len(poses)
    assert [stamp_s(p.header) for p in poses] == pytest.approx([k * 0.1 for k in range(len(poses))])
    r = glo("record", "--reindex", bag)
    out = json.loads(r.stdout)
    assert out["rewritten"] and out["messages"] == len(msgs)
    assert (bag / "metadata.yaml").exists()
    ts = typestore()
    fixed = read_all(bag, ts)
    assert sum(len(v) for v in fixed.values()) == len(msgs)
    assert [stamp_s(m.header) for _, m in fixed["/uav0/pose"]] == [stamp_s(p.header) for p in poses]
    assert (bag / f"{mcap_file.name}.truncated").exists()


def write_rosbags_bag(src: Path, dst: Path, topics, ts):
    """A new bag (rosbags' Writer, MCAP, metadata version 9) holding `topics` of `src`, each
    message decoded and encoded again by rosbags, at the recorded times and QoS."""
    with Reader(src) as r, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for c in r.connections:
            if c.topic in topics:
                conns[c.id] = w.add_connection(
                    c.topic, c.msgtype, typestore=ts,
                    offered_qos_profiles=c.ext.offered_qos_profiles)
        n = 0
        for c, t, raw in r.messages([c for c in r.connections if c.id in conns]):
            w.write(conns[c.id], t, ts.serialize_cdr(ts.deserialize_cdr(raw, c.msgtype), c.msgtype))
            n += 1
    return n


def test_a_rosbags_bag_replays_into_the_gateways(binaries, tmp_path):
    ts = typestore()
    original = tmp_path / "original"
    m = glo("mission", *SCENARIO, *SHORT, "--policy", "heuristic", "--json", "--domain-id", 174,
            "--record", original)
    # The live nodes join the recorded mission: they take only samples keyed with its id.
    mission_id = json.loads(m.stdout)["mission"]
    sim_out = ["/clock", "/eds", "/gains"] + [f"/uav{u}/{b}" for u in range(U) for b in ("pose", "neighbours", "status")]
    played = tmp_path / "rosbags_bag"
    n = write_rosbags_bag(original, played, sim_out, ts)
    meta = (played / "metadata.yaml").read_text()
    assert "version: 9" in meta and "ros_distro: rosbags" in meta

    dom = ["--domain-id", "175", "--loopback"]
    joined = [*dom, "--mission-id", mission_id]
    nodes = [start([BIN / "association_node", *SCENARIO, *SHORT, *joined], tmp_path / "association.log")]
    nodes += [start([BIN / "gateway_node", *SCENARIO, *SHORT, *joined, "--uav", u, "--policy", "heuristic"],
                    tmp_path / f"gateway_{u}.log") for u in range(U)]
    answers = tmp_path / "answers"
    ready = tmp_path / "ready"
    rec = start([BIN / "glo", "record", answers, *SCENARIO, *SHORT, *dom, "--ready-file", ready],
                tmp_path / "record.log")
    try:
        wait_for(ready, rec)
        r = glo("replay", played, *dom, "--wait-for-subscribers-s", 20, "--rate", 0.5, timeout=120)
        rep = json.loads(r.stdout)
        assert rep["published"] == n
        assert set(rep["topics"]) == set(sim_out)
    finally:
        assert stop(rec) == 0, (tmp_path / "record.log").read_text()[-2000:]
        for p in nodes:
            stop(p)
    want = read_all(original, ts)
    got = read_all(answers, ts)
    for u in range(U):
        def sp(ms):
            return [(stamp_s(m.header), m.header.frame_id, m.pose.position.x, m.pose.position.y,
                     m.pose.position.z, m.pose.orientation.z, m.pose.orientation.w) for _, m in ms]
        assert len(got[f"/uav{u}/setpoint"]) == 100
        assert sp(got[f"/uav{u}/setpoint"]) == sp(want[f"/uav{u}/setpoint"])
        lc = [(m.step, m.spreading_factor, m.tx_power_dbm) for _, m in got[f"/uav{u}/lora_config"]]
        assert lc == [(m.step, m.spreading_factor, m.tx_power_dbm) for _, m in want[f"/uav{u}/lora_config"]]
    # The live association node reproduced the recorded association too.
    assert [list(m.uav_of_ed) for _, m in got["/association"]] == [
        list(m.uav_of_ed) for _, m in want["/association"]]


def png(path: Path):
    from PIL import Image

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    return Image.open(path).convert("RGB")


def test_plot_draws_fig6_from_the_bag_and_the_trace(mission, tmp_path):
    a, b = tmp_path / "from_bag", tmp_path / "from_trace"
    ra = json.loads(glo("plot", mission["bag"], "--out", a, "--at-step", 120).stdout)
    rb = json.loads(glo("plot", mission["trace"], "--out", b, "--at-step", 120).stdout)
    assert (ra["steps"], ra["uavs"], ra["eds"], ra["quota"]) == (T, U, V, 16)
    assert (rb["steps"], rb["uavs"], rb["eds"], rb["quota"]) == (T, U, V, 16)
    blue, orange = (31, 119, 180), (255, 127, 14)
    for name in ("trajectories.png", "links_3d.png", "connected_eds.png"):
        im = png(a / name)
        colours = {c for _, c in im.getcolors(maxcolors=1 << 24)}
        assert blue in colours and orange in colours, name
        assert len(colours) > 50, name
    # Where both sources hold the same data, the pictures are the same pixel for pixel (the
    # bag's trajectories also draw the last move, to the pose at t = T).
    for name in ("links_3d.png", "connected_eds.png"):
        assert png(a / name).tobytes() == png(b / name).tobytes(), name
    r = glo("plot", mission["bag"], "--out", a, "--at-step", T + 5, check=False)
    assert r.returncode != 0 and "not a step of the mission" in r.stderr


def test_missing_and_corrupt_bags_are_refused_naming_the_file(binaries, tmp_path):
    r = glo("replay", tmp_path / "nope", check=False)
    assert r.returncode != 0 and "nope" in r.stderr and "does not exist" in r.stderr
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"this is not an MCAP file")
    r = glo("replay", junk, check=False)
    assert r.returncode != 0 and "junk_0.mcap" in r.stderr and "magic" in r.stderr
    (junk / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2]\n")
    r = glo("plot", junk, "--out", tmp_path / "o", check=False)
    assert r.returncode != 0 and "metadata.yaml" in r.stderr
    r = glo("record", junk, "--domain-id", 176, check=False)
    assert r.returncode != 0 and "already exists and is not empty" in r.stderr
    r = glo("record", tmp_path / "new", "--bag-version", 7, check=False)
    assert r.returncode != 0 and "--bag-version 7" in r.stderr
