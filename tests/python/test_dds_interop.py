"""Interoperability of the node suite with an independent DDS implementation, Cyclone DDS (the
`cyclonedds` wheel carries its C library), through the ROS 2 wire conventions alone: topic
`rt/<ros name>`, type `pkg::msg::dds_::Name_`, XCDR1 little endian (the IDL structs of
`ros2_idl.py`, written from the `.msg` files).

1. A Cyclone participant watches `glo mission` (separate RustDDS processes in lock step): it
   receives every pose of both UAVs, the ED layout, every gain matrix and every step's metrics,
   and each value equals an independent reference: `glo episode --trace` of the same scenario and
   policy (positions, metrics) and the path-loss formula evaluated here (gains).
2. Cyclone takes the gateway's place: with sim_node and association_node alone (1 UAV), the test
   reads the pose, computes a feasible move in Python and publishes its end point as the setpoint
   and a LoRa configuration; the sim flies exactly that move. Malformed answers (NaN, wrong frame,
   off-step stamp, SF out of table) are refused and the sim keeps waiting for a good one.

Cyclone is confined to loopback with multicast off (Linux `lo` has no multicast); it finds the RustDDS
participants by unicast SPDP to 127.0.0.1 over participant indices 0..=11, the slots RustDDS
itself announces to (`SPDP_LOCALHOST_PEER_COUNT` = 12), and RustDDS finds it the same way."""

import json
import math
import subprocess
import time

import pytest
import ros2_idl as idl
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from suite_procs import BIN, DT, ROOT, log_of, node_env, stamp_of, start, step_of_stamp, stop

# The largest RustDDS participant index that announces itself to localhost peers (RustDDS sends
# SPDP to 127.0.0.1 for indices 0..12); Cyclone probes indices 0..=MAX_PARTICIPANT_INDEX of its
# peer and takes the first free one for itself, so both sides cover the same slots.
MAX_PARTICIPANT_INDEX = 11
CYCLONEDDS_URI = (
    '<CycloneDDS><Domain Id="any">'
    "<General>"
    '<Interfaces><NetworkInterface name="lo"/></Interfaces>'
    "<AllowMulticast>false</AllowMulticast>"
    "</General>"
    "<Discovery>"
    "<ParticipantIndex>auto</ParticipantIndex>"
    f"<MaxAutoParticipantIndex>{MAX_PARTICIPANT_INDEX}</MaxAutoParticipantIndex>"
    '<Peers><Peer Address="127.0.0.1"/></Peers>'
    "</Discovery>"
    "</Domain></CycloneDDS>"
)

# The paper scenario's mission (`glo scenario`): T = 400 steps of dt = 0.5 s, UAVs at 150 m.
SCENARIO = ["--uavs", "2", "--eds", "50", "--seed", "7"]
ALTITUDE = 150.0
TOL = 1e-9

# Step topics: reliable, transient local (the suite's `qos::step`). Readers keep everything they
# get, so nothing is lost on this side however slowly the test takes samples.
READER_QOS = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepAll,
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
WRITER_QOS = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


@pytest.fixture
def binaries():
    """The release binaries; CI builds them before the Python tests (`scripts/test.sh`)."""
    names = ["glo", "sim_node", "association_node", "gateway_node"]
    missing = [n for n in names if not (BIN / n).exists()]
    assert not missing, f"{missing} not in {BIN}: run `cargo build --release --workspace` first"
    return {n: BIN / n for n in names}


@pytest.fixture
def cyclone(monkeypatch):
    """Makes Cyclone participants with the configuration above (in the environment before a
    domain's first participant reads it); deletes them, readers and writers included, at the end."""
    monkeypatch.setenv("CYCLONEDDS_URI", CYCLONEDDS_URI)
    made = []

    def participant(domain: int) -> DomainParticipant:
        made.append(DomainParticipant(domain))
        return made[-1]

    yield participant
    for dp in made:
        dp.__del__()  # dds_delete: the participant and all its entities, announced as gone


class Inbox:
    """A Cyclone reader and everything it has taken (valid samples only)."""

    def __init__(self, dp, topic_name: str, data_type):
        self.name = topic_name
        self.reader = DataReader(dp, Topic(dp, topic_name, data_type), qos=READER_QOS)
        self.data_type = data_type
        self.samples = []

    def poll(self):
        while True:
            got = self.reader.take(N=256)
            if not got:
                return
            self.samples += [s for s in got if isinstance(s, self.data_type)]

    def wait_for(self, pred, timeout: float, procs=()):
        """The first sample (new or already taken) satisfying `pred`, within `timeout` seconds."""
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            self.poll()
            for s in self.samples[seen:]:
                if pred(s):
                    return s
            seen = len(self.samples)
            for p in procs:
                assert p.poll() is None, f"{p.name} exited with {p.returncode} while waiting on {self.name}"
            if time.monotonic() > deadline:
                return None
            time.sleep(0.005)


def step_of(h) -> int:
    return step_of_stamp(h.stamp.sec, h.stamp.nanosec)


def yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def close(a: float, b: float, tol: float = TOL) -> bool:
    """Equal to `tol`, absolute for small values and relative for large ones (rates in bit/J)."""
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def path_loss_db(ch: dict, altitude: float, horizontal_sq: float) -> float:
    """L^G2A of eq. 10 (3-D distance, elevation in degrees), evaluated independently of the Rust
    code from the scenario's channel constants."""
    assert ch["path_loss_distance"] == "3d" and ch["elevation_unit"] == "degrees"
    phi = math.degrees(math.atan2(altitude, math.sqrt(horizontal_sq)))
    p_los = 1.0 / (1.0 + ch["los_vartheta"] * math.exp(-ch["los_lambda"] * (phi - ch["los_vartheta"])))
    d = math.sqrt(horizontal_sq + altitude * altitude)
    fspl = 20.0 * math.log10(4.0 * math.pi * ch["frequency_hz"] * d / ch["speed_of_light_mps"])
    return fspl + ch["eta_los_db"] * p_los + ch["eta_nlos_db"] * (1.0 - p_los)


def test_cyclone_watches_a_mission(binaries, cyclone, tmp_path):
    domain = 150
    trace_file = tmp_path / "trace.jsonl"
    ep = subprocess.run(
        [binaries["glo"], "episode", "--guard", "on", "--policy", "heuristic", *SCENARIO, "--trace", trace_file, "--json"],
        cwd=ROOT, capture_output=True, text=True, env=node_env(), timeout=60,
    )
    assert ep.returncode == 0, ep.stderr
    episode = json.loads(ep.stdout)
    lines = trace_file.read_text().splitlines()
    header, trace = json.loads(lines[0]), [json.loads(x) for x in lines[1:]]
    steps, n_uavs, n_eds = header["scenario"]["time"]["steps"], 2, 50
    assert [s["t"] for s in trace] == list(range(steps)) and steps == 400
    assert header["scenario"]["time"]["t_total_s"] / steps == DT
    assert header["scenario"]["uav"]["altitude_m"] == ALTITUDE

    # The Cyclone side is up, readers matched to nothing yet, before the suite starts.
    dp = cyclone(domain)
    poses = [Inbox(dp, f"rt/uav{u}/pose", idl.PoseStamped) for u in range(n_uavs)]
    eds = Inbox(dp, "rt/eds", idl.EdPositions)
    gains = Inbox(dp, "rt/gains", idl.GainMatrix)
    metrics = Inbox(dp, "rt/metrics", idl.StepMetrics)
    inboxes = [*poses, eds, gains, metrics]

    t0 = time.monotonic()
    mission = start(
        [binaries["glo"], "mission", "--policy", "heuristic", *SCENARIO, "--domain-id", domain,
         "--json", "--step-timeout-s", "20", "--timeout-s", "50"],
        tmp_path, "mission",
    )
    try:
        while mission.poll() is None:
            assert time.monotonic() - t0 < 55, "the mission took more than 55 s"
            for b in inboxes:
                b.poll()
            time.sleep(0.005)
        # Whatever was delivered before the writers left is in the readers' caches.
        for b in inboxes:
            b.poll()
    finally:
        stop(mission)
    elapsed = time.monotonic() - t0
    assert mission.returncode == 0, log_of(tmp_path, "mission")
    summary = json.loads((tmp_path / "mission.out").read_text())
    for k in ("ee_mbit_per_j", "ee_global_mbit_per_j", "reward_sum", "associated_mean", "arrived"):
        assert close(summary[k], episode[k]), (k, summary[k], episode[k])

    # Poses: all T + 1 (steps 0..T), each once, frame `map`, stamped t dt, at 150 m, where the
    # episode put the UAV; the yaw is the direction of the last move (towards the CS at t = 0).
    cs = header["cs"]
    for u, box in enumerate(poses):
        by_step = {}
        for s in box.samples:
            t = step_of(s.header)
            assert t not in by_step, f"uav{u}: pose of step {t} twice"
            by_step[t] = s
        assert sorted(by_step) == list(range(steps + 1)), (
            f"uav{u}: {len(by_step)} of {steps + 1} poses; missing {sorted(set(range(steps + 1)) - set(by_step))[:20]}"
        )
        xy = []
        for t in range(steps + 1):
            s = by_step[t]
            assert s.header.frame_id == "map"
            assert (s.header.stamp.sec, s.header.stamp.nanosec) == stamp_of(t)
            p, q = s.pose.position, s.pose.orientation
            assert p.z == ALTITUDE
            if t < steps:
                ref = trace[t]["uav"][u]
                assert abs(p.x - ref["x"]) <= TOL and abs(p.y - ref["y"]) <= TOL, (u, t, p, ref)
            xy.append((p.x, p.y))
            assert q.x == 0.0 and q.y == 0.0 and abs(q.z * q.z + q.w * q.w - 1.0) <= 1e-12
        yaw = math.atan2(cs[1] - xy[0][1], cs[0] - xy[0][0])
        for t in range(steps + 1):
            if t > 0:
                dx, dy = xy[t][0] - xy[t - 1][0], xy[t][1] - xy[t - 1][1]
                # The move of step t-1 covered speed x dt (the trace's speed of that step).
                assert abs(math.hypot(dx, dy) - trace[t - 1]["uav"][u]["speed"] * DT) <= 1e-6, (u, t)
                if math.hypot(dx, dy) > 1e-9:
                    yaw = math.atan2(dy, dx)
            assert angle_diff(yaw_of(by_step[t].pose.orientation), yaw) <= 1e-9, (u, t)

    # The ED layout (latched), as the trace's header has it, on the ground.
    assert len(eds.samples) == 1
    e = eds.samples[0]
    assert e.header.frame_id == "map" and len(e.positions) == n_eds
    for p, ref in zip(e.positions, header["eds"]):
        assert (p.x, p.y, p.z) == (ref[0], ref[1], 0.0)

    # Gains of every step 0..T-1: G[t] = -L^G2A from the trace's positions, row-major U x V.
    ch = header["scenario"]["channel"]
    g_by_step = {g.step: g for g in gains.samples}
    assert sorted(g_by_step) == list(range(steps)), f"{len(g_by_step)} of {steps} gain matrices"
    worst = 0.0
    for t, g in g_by_step.items():
        assert step_of(g.header) == t and (g.n_uavs, g.n_eds) == (n_uavs, n_eds)
        assert len(g.gain_db) == n_uavs * n_eds
        for u in range(n_uavs):
            x, y = trace[t]["uav"][u]["x"], trace[t]["uav"][u]["y"]
            for v, (ex, ey) in enumerate(header["eds"]):
                ref = -path_loss_db(ch, ALTITUDE, (x - ex) ** 2 + (y - ey) ** 2)
                worst = max(worst, abs(g.gain_db[u * n_eds + v] - ref))
    assert worst <= TOL, f"gains differ from the path-loss formula by up to {worst:.3e} dB"

    # Metrics of every step: the trace's energy efficiency, rates, powers, associations, rewards.
    m_by_step = {m.step: m for m in metrics.samples}
    p_circuit = header["scenario"]["lora"]["p_circuit_w"]
    assert sorted(m_by_step) == list(range(steps)), f"{len(m_by_step)} of {steps} metrics"
    for t, m in m_by_step.items():
        ref = trace[t]
        assert step_of(m.header) == t and m.done == (t == steps - 1)
        assert close(m.ee_sys_bit_per_j, ref["ee_sys"]) and close(m.ee_global_bit_per_j, ref["ee_global"]), t
        assert list(m.associated) == [len(r["associated"]) for r in ref["uav"]], t
        assert list(m.decoded) == [r["decoded"] for r in ref["uav"]], t
        for got, key in ((m.zeta_bit_per_j, "zeta"), (m.rate_bps, "rate_bps")):
            assert len(got) == n_uavs and all(close(a, r[key]) for a, r in zip(got, ref["uav"])), (t, key)
        # The EDs' transmit power: n_u EDs at the UAV's TP; the trace's ED power adds their circuits.
        assert len(m.ed_tx_power_w) == n_uavs
        for a, r in zip(m.ed_tx_power_w, ref["uav"]):
            n = len(r["associated"])
            assert close(a, n * 10.0 ** ((r["tp_dbm"] - 30.0) / 10.0)), (t, a, r)
            assert close(a + n * p_circuit, r["ed_power_w"]), (t, a, r)
        assert len(m.reward) == n_uavs and all(close(a, b) for a, b in zip(m.reward, ref["reward"])), t
        assert close(m.team_reward, sum(ref["reward"])), t
    print(f"\nCyclone watched a {steps}-step mission ({elapsed:.1f} s): "
          f"{sum(len(b.samples) for b in inboxes)} samples, gains within {worst:.1e} dB")


# --- Cyclone as a gateway ------------------------------------------------------------------------

# A 4-step mission (dt stays 0.5 s) with one UAV, which starts at (0, 0) (`start_positions`).
GW_STEPS = 4
GW_SCENARIO = ["--uavs", "1", "--eds", "50", "--seed", "7",
               "--set", f"time.steps={GW_STEPS}", "--set", f"time.t_total_s={GW_STEPS * DT}"]
CS = (900.0, 900.0)
AREA = (1000.0, 1000.0)
CONE = math.radians(120.0)
DIRECTION_STEPS, SPEED_STEPS, S_MAX = 16, 5, 30.0
# (direction index, speed index) flown at each step: straight at the CS at 12 m/s, then 30 deg
# right of it at 6 m/s, 30 deg left at 18 m/s, and straight at 24 m/s (all below P_max).
PLAN = [(8, 2), (4, 1), (12, 3), (8, 4)]
# The LoRa configuration commanded at each step (SF 7..12, TP one of 2, 5, 8, 11, 14 dBm).
LORA = [(9, 8.0), (7, 14.0), (12, 2.0), (10, 5.0)]


def feasible_move(x: float, y: float, d: int, s: int) -> tuple[float, float, float]:
    """End point and heading of move (direction d, speed s) from (x, y), eqs. 1-2 in float64 in the
    order the model evaluates them: theta_d = -beta/2 + beta d / N, heading = atan2(cs - q) -
    theta_d, q + (cos, sin) (speed dt), clipped to the area."""
    theta = -CONE / 2.0 + CONE * d / DIRECTION_STEPS
    speed = S_MAX * s / SPEED_STEPS
    h = math.atan2(CS[1] - y, CS[0] - x) - theta
    step = speed * DT
    nx, ny = x + math.cos(h) * step, y + math.sin(h) * step
    return min(max(nx, 0.0), AREA[0]), min(max(ny, 0.0), AREA[1]), h


def pose_msg(t: int, x: float, y: float, frame: str = "map", stamp=None) -> idl.PoseStamped:
    sec, ns = stamp if stamp is not None else stamp_of(t)
    return idl.PoseStamped(
        header=idl.Header(stamp=idl.Time(sec, ns), frame_id=frame),
        pose=idl.Pose(position=idl.Point(x, y, ALTITUDE)),
    )


# The mission the sim and association node of the Cyclone-gateway test belong to; the Cyclone
# gateway keys its LoRa configurations with it, which vouches for its setpoints.
MISSION = 0xC0FFEE


def lora_msg(t: int, sf: int, tp: float, mission: int = MISSION) -> idl.LoraConfig:
    sec, ns = stamp_of(t)
    return idl.LoraConfig(header=idl.Header(stamp=idl.Time(sec, ns), frame_id=""), mission=mission,
                          step=t, spreading_factor=sf, tx_power_dbm=tp)


def test_cyclone_gateway_flies_the_uav(binaries, cyclone, tmp_path):
    domain = 151
    dp = cyclone(domain)
    pose = Inbox(dp, "rt/uav0/pose", idl.PoseStamped)
    status = Inbox(dp, "rt/uav0/status", idl.UavStatus)
    metrics = Inbox(dp, "rt/metrics", idl.StepMetrics)
    assoc = Inbox(dp, "rt/association", idl.Association)
    setpoint = DataWriter(dp, Topic(dp, "rt/uav0/setpoint", idl.PoseStamped), qos=WRITER_QOS)
    lora = DataWriter(dp, Topic(dp, "rt/uav0/lora_config", idl.LoraConfig), qos=WRITER_QOS)
    # A second Cyclone participant that never sends a LoRa configuration of the mission: its
    # setpoints must never fly the UAV.
    stranger = cyclone(domain)
    stranger_sp = DataWriter(stranger, Topic(stranger, "rt/uav0/setpoint", idl.PoseStamped), qos=WRITER_QOS)
    # Gateway 0's heartbeat topic (heartbeat QoS: best effort, volatile, keep last 1), on which
    # only gateway 0 may beat.
    hb_qos = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1),
                 Policy.DataRepresentation(use_cdrv0_representation=True))
    gw_heartbeat = DataWriter(dp, Topic(dp, "rt/uav0/gateway_heartbeat", idl.Heartbeat), qos=hb_qos)

    t0 = time.monotonic()
    common = [*GW_SCENARIO, "--domain-id", domain, "--loopback", "--mission-id", f"{MISSION:x}"]
    sim = start([binaries["sim_node"], *common, "--step-timeout-s", "20", "--linger-s", "1"], tmp_path, "sim")
    association = start([binaries["association_node"], *common], tmp_path, "association")
    procs = (sim, association)
    flown = []
    try:
        first = pose.wait_for(lambda s: step_of(s.header) == 0, 20, procs)
        assert first is not None, "no pose of step 0 from the sim within 20 s"
        assert (first.pose.position.x, first.pose.position.y, first.pose.position.z) == (0.0, 0.0, ALTITUDE)
        assert angle_diff(yaw_of(first.pose.orientation), math.atan2(CS[1], CS[0])) <= 1e-12
        x, y = 0.0, 0.0
        for t, ((d, s), (sf, tp)) in enumerate(zip(PLAN, LORA)):
            nx, ny, h = feasible_move(x, y, d, s)
            if t == 1:
                # Refused answers: the sim logs each and keeps waiting for step 1.
                lora.write(lora_msg(t, 13, tp))                      # SF out of the table
                lora.write(lora_msg(t, sf, tp, mission=0xBAD))       # another mission's
                stranger_sp.write(pose_msg(t, 900.0, 900.0))         # a participant never vouched
                setpoint.write(pose_msg(t, math.nan, ny))            # not finite
                setpoint.write(pose_msg(t, nx, ny, frame="odom"))    # not in frame `map`
                setpoint.write(pose_msg(t, nx, ny, stamp=(0, 750_000_000)))  # no step's sim time
                for seq in range(3):  # gateway 1's heartbeat on gateway 0's topic (best effort)
                    gw_heartbeat.write(idl.Heartbeat(mission=MISSION, node="gateway", uav=1, seq=seq))
                lora.write(lora_msg(t, sf, tp))
                late = pose.wait_for(lambda m: step_of(m.header) == t + 1, 1.5, procs)
                assert late is None, "the sim completed step 1 on refused setpoints"
                refused = log_of(tmp_path, "sim")
                for what in ("refused a LoRa configuration outside the scenario's tables",
                             "ignored a sample of mission 0000000000000bad (this is mission 0000000000c0ffee)",
                             "refused a setpoint: it must be finite and in frame `map`",
                             "refused a setpoint whose stamp is no step's sim time"):
                    assert what in refused, f"the sim did not log `{what}`:\n{refused}"
                assert refused.count("refused a setpoint: it must be finite") == 2, refused
            else:
                lora.write(lora_msg(t, sf, tp))
            setpoint.write(pose_msg(t, nx, ny))
            got = pose.wait_for(lambda m: step_of(m.header) == t + 1, 20, procs)
            assert got is not None, f"no pose of step {t + 1}: the sim did not take the setpoint of step {t}"
            p = got.pose.position
            assert got.header.frame_id == "map" and p.z == ALTITUDE
            assert abs(p.x - nx) <= TOL and abs(p.y - ny) <= TOL, (t, (p.x, p.y), (nx, ny))
            assert angle_diff(yaw_of(got.pose.orientation), h) <= 1e-9, t
            flown.append((p.x, p.y))
            x, y = p.x, p.y

            st = status.wait_for(lambda m: m.step == t + 1, 5, procs)
            assert st is not None, f"no status of step {t + 1}"
            assert st.speed_mps == S_MAX * s / SPEED_STEPS, (t, st)
            assert st.propulsion_power_w > 0 and not st.returning and not st.collision and not st.arrived
            m = metrics.wait_for(lambda m: m.step == t, 5, procs)
            a = assoc.wait_for(lambda m: m.step == t, 5, procs)
            assert m is not None and a is not None, f"no metrics / association of step {t}"
            assert list(m.associated) == [sum(1 for v in a.uav_of_ed if v == 0)], t
            assert list(m.decoded)[0] <= list(m.associated)[0] and m.done == (t == GW_STEPS - 1)
            assert m.ee_sys_bit_per_j > 0 and len(m.ed_tx_power_w) == 1
        # After step T-1 the sim publishes the final state and exits with the summary.
        assert sim.wait(timeout=20) == 0, log_of(tmp_path, "sim")
    finally:
        for p in procs:
            stop(p)
    summary = json.loads((tmp_path / "sim.out").read_text())
    assert summary["steps"] == GW_STEPS and summary["uavs"] == 1, summary
    assert summary["mission"] == f"{MISSION:016x}"
    # Each drop is counted under its topic: the refused ones, the other mission's LoRa
    # configuration, and the stranger's setpoint, which waited for a voucher that never came.
    # The forged heartbeats are best effort: at least one arrived, none was taken.
    dropped = dict(summary["dropped"])
    forged = dropped.pop("/uav0/gateway_heartbeat", {})
    assert list(forged) == ["refused"] and 1 <= forged["refused"] <= 3, summary["dropped"]
    assert summary["gateways"]["events"] == [], summary["gateways"]
    assert dropped == {
        "/uav0/lora_config": {"other_mission": 1, "refused": 1},
        "/uav0/setpoint": {"refused": 3, "unvouched": 1},
    }, summary["dropped"]
    assert "inputs were refused during the mission" in log_of(tmp_path, "sim")
    print(f"\nCyclone flew {GW_STEPS} steps as gateway 0 ({time.monotonic() - t0:.1f} s): {flown}")


def test_mavros_names_by_remapping(binaries, cyclone, tmp_path):
    """The suite under MAVROS's topic names with no code, only ROS 2 remapping rules
    (`--ros-args -r`) in a suite description: each gateway publishes its setpoints on
    /uavN/mavros/setpoint_position/local (MAVROS's setpoint input for a vehicle in namespace
    uavN) and the sim, playing the vehicle, reads them there. A Cyclone reader on the MAVROS name
    sees every setpoint (geometry_msgs/PoseStamped, frame `map`, ENU), nothing is left on the
    old name, and the mission still equals `glo episode`."""
    domain = 152
    mavros = [f"/uav{u}/mavros/setpoint_position/local" for u in range(2)]
    sim_rules = [x for u in range(2) for x in ("-r", f"/uav{u}/setpoint:={mavros[u]}")]
    suite = tmp_path / "suite.toml"
    suite.write_text(
        "[[node]]\nname = 'sim'\nexecutable = 'sim_node'\nmain = true\n"
        f"args = ['--config', '{{config}}', '--ros-args', {', '.join(repr(a) for a in sim_rules)}]\n"
        "[[node]]\nname = 'association'\nexecutable = 'association_node'\nargs = ['--config', '{config}']\n"
        "[[node]]\nname = 'gateway_{uav}'\nexecutable = 'gateway_node'\nper_uav = true\n"
        "args = ['--config', '{config}', '--uav', '{uav}', '--ros-args', '-r',"
        " '/uav{uav}/setpoint:=/uav{uav}/mavros/setpoint_position/local']\n"
    )
    ep = subprocess.run(
        [binaries["glo"], "episode", "--guard", "on", "--policy", "heuristic", *SCENARIO, "--json"],
        cwd=ROOT, capture_output=True, text=True, env=node_env(), timeout=60,
    )
    assert ep.returncode == 0, ep.stderr
    episode = json.loads(ep.stdout)
    dp = cyclone(domain)
    remapped = [Inbox(dp, "rt" + m, idl.PoseStamped) for m in mavros]
    old = Inbox(dp, "rt/uav0/setpoint", idl.PoseStamped)
    mission = start(
        [binaries["glo"], "mission", "--policy", "heuristic", *SCENARIO, "--domain-id", domain,
         "--json", "--suite", suite, "--step-timeout-s", "20", "--timeout-s", "50"],
        tmp_path, "mission",
    )
    t0 = time.monotonic()
    try:
        while mission.poll() is None:
            assert time.monotonic() - t0 < 55, "the mission took more than 55 s"
            for b in (*remapped, old):
                b.poll()
            time.sleep(0.005)
        for b in (*remapped, old):
            b.poll()
    finally:
        stop(mission)
    assert mission.returncode == 0, log_of(tmp_path, "mission")
    summary = json.loads((tmp_path / "mission.out").read_text())
    for k in ("ee_mbit_per_j", "ee_global_mbit_per_j", "reward_sum", "associated_mean", "arrived"):
        assert close(summary[k], episode[k]), (k, summary[k], episode[k])
    for u, box in enumerate(remapped):
        steps = sorted({step_of(s.header) for s in box.samples})
        assert steps == list(range(400)), f"uav{u}: setpoints of {len(steps)} steps on {mavros[u]}"
        assert all(s.header.frame_id == "map" for s in box.samples)
    assert old.samples == [], "setpoints still published under /uav0/setpoint"


def fly_mavros_pose(binaries, cyclone, tmp_path, domain, forge):
    """Flies the mission of the two tests below; with `forge`, a second Cyclone participant
    publishes, from step 3 on, a pose 20 m east of the vehicle's on the same topic (the issue's
    attack: hops small enough to pass the jump check). Returns the sim's summary, the positions
    published by the genuine vehicle, the poses the sim reported (after step 0), the forged
    positions, the origin and the setpoints read."""
    steps = 30
    scenario = ["--uavs", "1", "--eds", "20", "--seed", "7",
                "--set", f"time.steps={steps}", "--set", f"time.t_total_s={steps * DT}"]
    dp = cyclone(domain)
    sensor = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5),
                 Policy.DataRepresentation(use_cdrv0_representation=True))
    local_pose = DataWriter(dp, Topic(dp, "rt/uav0/mavros/local_position/pose", idl.PoseStamped), qos=sensor)
    forger = None
    if forge:
        other = cyclone(domain)
        forger = DataWriter(other, Topic(other, "rt/uav0/mavros/local_position/pose", idl.PoseStamped), qos=sensor)
    setpoints = Inbox(dp, "rt/uav0/mavros/setpoint_position/local", idl.PoseStamped)
    pose = Inbox(dp, "rt/uav0/pose", idl.PoseStamped)
    common = [*scenario, "--domain-id", domain, "--loopback", "--mission-id", "5eed"]
    sim = start([binaries["sim_node"], *common, "--vehicle-source", "ros-pose", "--linger-s", "1",
                 "--ros-args", "-r", "/uav0/vehicle_pose:=/uav0/mavros/local_position/pose"], tmp_path, "sim")
    association = start([binaries["association_node"], *common], tmp_path, "association")
    gateway = start([binaries["gateway_node"], *common, "--uav", "0", "--policy", "heuristic",
                     "--ros-args", "-r", "/uav0/setpoint:=/uav0/mavros/setpoint_position/local"],
                    tmp_path, "gateway")
    procs = (sim, association, gateway)
    published, forged = set(), set()
    t0 = time.monotonic()
    try:
        first = pose.wait_for(lambda s: step_of(s.header) == 0, 20, procs)
        assert first is not None, "no pose of step 0"
        origin = (first.pose.position.x, first.pose.position.y)
        local = (0.0, 0.0)
        while sim.poll() is None:
            setpoints.poll()
            pose.poll()
            if setpoints.samples:
                p = setpoints.samples[-1].pose.position
                local = (p.x - origin[0], p.y - origin[1])
            now = time.time()
            stamp = idl.Header(stamp=idl.Time(sec=int(now), nanosec=int((now % 1) * 1e9)), frame_id="map")
            m = idl.PoseStamped(header=stamp)
            m.pose.position = idl.Point(x=local[0], y=local[1], z=ALTITUDE)
            local_pose.write(m)
            published.add((origin[0] + local[0], origin[1] + local[1]))
            if forger is not None and any(step_of(s.header) >= 3 for s in pose.samples):
                f = idl.PoseStamped(header=stamp)
                f.pose.position = idl.Point(x=local[0] + 20.0, y=local[1], z=ALTITUDE)
                forger.write(f)
                forged.add((origin[0] + local[0] + 20.0, origin[1] + local[1]))
            assert time.monotonic() - t0 < 60, "the mission did not end"
            time.sleep(0.05)
        assert sim.returncode == 0, log_of(tmp_path, "sim")
        pose.poll()
    finally:
        for p in procs:
            stop(p)
    summary = json.loads((tmp_path / "sim.out").read_text())
    reported = [(p.pose.position.x, p.pose.position.y) for p in pose.samples if step_of(p.header) > 0]
    return summary, published, reported, forged, origin, setpoints


def test_mavros_pose_drives_the_sim_by_remapping(binaries, cyclone, tmp_path):
    """The other direction of MAVROS, again by remapping alone: the sim takes UAV 0's position
    from MAVROS's /uav0/mavros/local_position/pose (`--vehicle-source ros-pose` with
    /uav0/vehicle_pose remapped onto it; ENU about the vehicle's origin, frame `map`, sensor QoS)
    and the gateway publishes on /uav0/mavros/setpoint_position/local. Cyclone plays MAVROS with
    an ideal vehicle: it reads each setpoint and publishes the vehicle there. The poses the sim
    reports are the ones Cyclone published, and the UAV flies towards the CS."""
    summary, published, reported, _, origin, setpoints = fly_mavros_pose(binaries, cyclone, tmp_path, 153, False)
    assert summary["vehicles"]["source"] == "ros-pose", summary
    assert summary["vehicles"]["refused_reports"] == [0], summary["vehicles"]
    assert reported and all(r in published or r == origin for r in reported), (reported[:5], list(published)[:5])
    last = reported[-1]
    assert math.hypot(last[0] - origin[0], last[1] - origin[1]) > 50.0, (origin, last)
    assert all(s.header.frame_id == "map" for s in setpoints.samples)
    print(f"\nMAVROS by remapping: {len(setpoints.samples)} setpoints read, the UAV flew from {origin} to {last}")


def test_vehicle_poses_from_another_participant_are_refused(binaries, cyclone, tmp_path):
    """Issue 27, hostile positions: once the vehicle's first good pose came from one participant,
    poses from another one on the same topic (20 m hops, which pass the jump check) are refused
    and counted, and the sim reports none of them."""
    summary, published, reported, forged, origin, _ = fly_mavros_pose(binaries, cyclone, tmp_path, 154, True)
    assert forged, "the forger published nothing"
    refused = summary["vehicles"]["refused_reports"][0]
    assert refused > 0, summary["vehicles"]
    assert summary["dropped"] == {"UAV 0's vehicle position": {"refused": refused}}, summary["dropped"]
    assert reported and all(r in published or r == origin for r in reported), (reported[:5], list(forged)[:5])
    assert not any(r in forged for r in reported)
    print(f"\nforged poses at {len(forged)} distinct positions, {refused} samples refused, none flown")
