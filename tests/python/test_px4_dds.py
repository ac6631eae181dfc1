"""PX4's ROS 2 interface (uXRCE-DDS, px4_msgs of PX4 v1.16) against an independent peer: Cyclone
DDS with types built from the vendored `.msg` files (`px4_idl.py`), never from the Rust code.

1. Cyclone watches `glo mission --px4-dds` (gateways with `--px4-dds`, stand-in PX4s of
   `vehicle_node`, the sim taking positions from PX4's `VehicleLocalPosition`): it decodes every
   `TrajectorySetpoint`, `OffboardControlMode` and `VehicleCommand` on `/fmu/in/*` (UAV 0) and
   `/px4_1/fmu/in/*` (UAV 1), and each setpoint equals, in NED about the UAV's start, the
   gateway's own `/uavN/setpoint` of the same step.
2. Cyclone is PX4: with sim_node (`--vehicle-source px4-dds`, real time), association_node and
   gateway_node `--px4-dds`, it publishes `VehicleStatus` and `VehicleLocalPosition` and moves
   the vehicle; the UAV the sim reports (`/uav0/pose`) is where Cyclone put it. A NaN and a jump
   of 500 m are refused and counted, never reported; a vehicle that stops reporting is lost
   within 1 s (the sim logs it, `/metrics` flags it) and back when it reports again, and the
   gateway holds meanwhile."""

import json
import math
import threading
import time
from datetime import datetime

from cyclonedds.core import Policy, Qos
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

import ros2_idl as idl
from px4_idl import px4_types
from test_dds_interop import (  # noqa: F401 - fixtures
    ALTITUDE,
    Inbox,
    binaries,
    cyclone,
    log_of,
    start,
    step_of,
    stop,
    yaw_of,
)

PX4 = px4_types()
# PX4's bridge: its readers of /fmu/in are best effort and volatile; its writers of /fmu/out
# best effort and transient local (see glo_ros::px4). Cyclone reads and writes the same way.
IN_READER = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepAll,
                Policy.DataRepresentation(use_cdrv0_representation=True))
OUT_WRITER = Qos(Policy.Reliability.BestEffort, Policy.Durability.TransientLocal,
                 Policy.History.KeepLast(1), Policy.DataRepresentation(use_cdrv0_representation=True))


class Px4Inbox(Inbox):
    """An Inbox on a PX4 topic, with the bridge's QoS; each sample with its arrival time."""

    def __init__(self, dp, topic_name: str, data_type):
        self.name = topic_name
        self.reader = DataReader(dp, Topic(dp, topic_name, data_type), qos=IN_READER)
        self.data_type = data_type
        self.samples = []
        self.arrivals = []

    def poll(self):
        while True:
            got = self.reader.take(N=256)
            if not got:
                return
            now = time.monotonic()
            for s in got:
                if isinstance(s, self.data_type):
                    self.samples.append(s)
                    self.arrivals.append(now)


def f32(x: float) -> float:
    """x rounded to float32, as PX4's messages carry it."""
    import struct
    return struct.unpack("<f", struct.pack("<f", x))[0]


def ned_of(enu, origin):
    """The NED offset of a map-frame (ENU) point from `origin` (as every PX4 frame: x north)."""
    return (enu[1] - origin[1], enu[0] - origin[0], -(enu[2] - origin[2]))


def test_cyclone_decodes_the_px4_traffic_of_a_mission(binaries, cyclone, tmp_path):
    domain = 161
    dp = cyclone(domain)
    ns = {0: "", 1: "/px4_1"}
    sp = {u: Px4Inbox(dp, f"rt{ns[u]}/fmu/in/trajectory_setpoint", PX4["TrajectorySetpoint"]) for u in ns}
    mode = {u: Px4Inbox(dp, f"rt{ns[u]}/fmu/in/offboard_control_mode", PX4["OffboardControlMode"]) for u in ns}
    cmd = {u: Px4Inbox(dp, f"rt{ns[u]}/fmu/in/vehicle_command", PX4["VehicleCommand"]) for u in ns}
    ros_sp = {u: Inbox(dp, f"rt/uav{u}/setpoint", idl.PoseStamped) for u in ns}
    pose = {u: Inbox(dp, f"rt/uav{u}/pose", idl.PoseStamped) for u in ns}
    t0 = time.monotonic()
    mission = start([binaries["glo"], "mission", "--json", "--px4-dds", "--policy", "heuristic",
                     "--domain-id", domain, "--uavs", "2", "--eds", "50", "--seed", "3"], tmp_path, "mission")
    try:
        while mission.poll() is None:
            for box in (*sp.values(), *mode.values(), *cmd.values(), *ros_sp.values(), *pose.values()):
                box.poll()
            assert time.monotonic() - t0 < 120, "the mission did not end within 120 s"
            time.sleep(0.01)
        for box in (*sp.values(), *mode.values(), *cmd.values(), *ros_sp.values(), *pose.values()):
            box.poll()
    finally:
        stop(mission)
    assert mission.returncode == 0, log_of(tmp_path, "mission")
    summary = json.loads((tmp_path / "mission.out").read_text())
    assert summary["vehicles"]["source"] == "px4-dds" and summary["steps"] == 400, summary
    for u in ns:
        start_pose = next(p for p in pose[u].samples if step_of(p.header) == 0).pose.position
        origin = (start_pose.x, start_pose.y, 0.0)
        by_step = {step_of(m.header): m for m in ros_sp[u].samples}
        assert sorted(by_step) == list(range(400)), f"UAV {u}: the gateway's /uav{u}/setpoint"
        stamps = {}
        for s in sp[u].samples:
            assert s.timestamp % 500_000 == 0, s.timestamp
            stamps.setdefault(s.timestamp // 500_000, []).append(s)
        # Best effort, but the stream repeats the latest setpoint: nearly every step arrives.
        assert len(stamps) >= 396, f"UAV {u}: TrajectorySetpoints of only {len(stamps)} steps"
        for t, got in stamps.items():
            want = by_step[t]
            p = want.pose.position
            n = ned_of((p.x, p.y, p.z), origin)
            yaw_ned = math.remainder(math.pi / 2 - yaw_of(want.pose.orientation), 2 * math.pi)
            for s in got:
                assert list(s.position) == [f32(n[0]), f32(n[1]), f32(n[2])], (u, t, s.position, n)
                assert abs(math.remainder(s.yaw - yaw_ned, 2 * math.pi)) <= 1e-6, (u, t)
                assert all(math.isnan(a) for a in s.acceleration) and math.isnan(s.yawspeed)
            assert f32(-ALTITUDE) == got[0].position[2]
        # The offboard heartbeat: position control only, above 2 Hz all mission long.
        m = mode[u]
        assert m.samples and all(s.position and not (s.velocity or s.acceleration or s.attitude
                                                     or s.body_rate or s.thrust_and_torque
                                                     or s.direct_actuator) for s in m.samples)
        gaps = [b - a for a, b in zip(m.arrivals, m.arrivals[1:])]
        assert max(gaps) < 0.5, f"UAV {u}: OffboardControlMode gap of {max(gaps):.2f} s"
        # OFFBOARD (176, custom main mode 6) and arm (400, 1) for PX4 system u + 1.
        cmds = [(c.command, c.param1, c.param2, c.target_system, c.target_component, c.from_external)
                for c in cmd[u].samples]
        assert (176, 1.0, 6.0, u + 1, 1, True) in cmds, cmds
        assert (400, 1.0, 0.0, u + 1, 1, True) in cmds, cmds
        assert cmds.index((176, 1.0, 6.0, u + 1, 1, True)) < cmds.index((400, 1.0, 0.0, u + 1, 1, True))
    print(f"\nCyclone decoded {sum(len(b.samples) for b in sp.values())} TrajectorySetpoints, "
          f"{sum(len(b.samples) for b in mode.values())} OffboardControlModes, "
          f"{sum(len(b.samples) for b in cmd.values())} VehicleCommands")


# The mission of test 2: one UAV, 40 steps of dt = 0.5 s in real time.
STEPS = 40
SCENARIO = ["--uavs", "1", "--eds", "20", "--seed", "3",
            "--set", f"time.steps={STEPS}", "--set", f"time.t_total_s={STEPS * 0.5}"]


def log_time(line: str) -> float:
    """The UNIX time of a tracing log line (RFC 3339, UTC)."""
    stamp = line.split()[0].rstrip("Z")
    return datetime.fromisoformat(stamp + "+00:00").timestamp()


def test_cyclone_as_px4_moves_the_uav_the_sim_reports(binaries, cyclone, tmp_path):
    domain = 162
    dp = cyclone(domain)
    position = DataWriter(dp, Topic(dp, "rt/fmu/out/vehicle_local_position", PX4["VehicleLocalPosition"]),
                          qos=OUT_WRITER)
    status = DataWriter(dp, Topic(dp, "rt/fmu/out/vehicle_status_v1", PX4["VehicleStatus"]), qos=OUT_WRITER)
    setpoints = Px4Inbox(dp, "rt/fmu/in/trajectory_setpoint", PX4["TrajectorySetpoint"])
    pose = Inbox(dp, "rt/uav0/pose", idl.PoseStamped)
    metrics = Inbox(dp, "rt/metrics", idl.StepMetrics)
    t0 = time.monotonic()
    # PX4's own status: offboard (14), armed (2), system 1.
    st = PX4["VehicleStatus"](nav_state=14, arming_state=2, system_id=1, component_id=1)

    def vlp(x_ned, y_ned, valid=True):
        return PX4["VehicleLocalPosition"](timestamp=int(time.monotonic() * 1e6), xy_valid=valid,
                                           z_valid=True, v_xy_valid=True, v_z_valid=True,
                                           x=x_ned, y=y_ned, z=-ALTITUDE)

    # Cyclone's PX4 publishes at 20 Hz where `where["at"]` says (nothing while it is None),
    # from before the nodes start, as a running PX4 would.
    where = {"at": (0.0, 0.0), "stop": False, "last_sent": None}

    def px4():
        while not where["stop"]:
            if where["at"] is not None:
                position.write(vlp(*where["at"]))
                where["last_sent"] = time.time()
            status.write(st)
            time.sleep(0.05)

    thread = threading.Thread(target=px4, daemon=True)
    thread.start()
    common = [*SCENARIO, "--domain-id", domain, "--loopback", "--mission-id", "5eed"]
    sim = start([binaries["sim_node"], *common, "--vehicle-source", "px4-dds", "--linger-s", "1"], tmp_path, "sim")
    association = start([binaries["association_node"], *common], tmp_path, "association")
    gateway = start([binaries["gateway_node"], *common, "--uav", "0", "--policy", "heuristic", "--px4-dds"],
                    tmp_path, "gateway")
    procs = (sim, association, gateway)
    try:
        first = pose.wait_for(lambda s: step_of(s.header) == 0, 20, procs)
        assert first is not None, "no pose of step 0"
        origin = (first.pose.position.x, first.pose.position.y)
        # 20 m north and 10 m east of the start for 2 s; a NaN and a 500 m jump; then 40 m east.
        where["at"] = (20.0, 10.0)
        time.sleep(2.0)
        position.write(vlp(math.nan, 10.0))     # not finite: refused
        position.write(vlp(520.0, 10.0))        # a 500 m jump: refused
        where["at"] = (20.0, 40.0)
        time.sleep(2.0)
        # Silence for 2 s: the sim loses the vehicle, the gateway holds; then back.
        where["at"] = None
        time.sleep(0.1)
        silent_from = where["last_sent"]
        time.sleep(1.9)
        where["at"] = (20.0, 40.0)
        while sim.poll() is None:
            for box in (pose, metrics, setpoints):
                box.poll()
            assert time.monotonic() - t0 < 90, "the mission did not end"
            time.sleep(0.05)
        assert sim.returncode == 0, log_of(tmp_path, "sim")
        pose.poll()
        metrics.poll()
        setpoints.poll()
    finally:
        where["stop"] = True
        thread.join(timeout=5)
        for p in procs:
            stop(p)
    # The poses the sim reported: the start (where Cyclone's PX4 first was), then where Cyclone
    # put the vehicle, never the NaN or the jump.
    seen = {(round(p.pose.position.x - origin[0], 3), round(p.pose.position.y - origin[1], 3))
            for p in pose.samples}
    assert seen <= {(0.0, 0.0), (10.0, 20.0), (40.0, 20.0)}, seen
    assert {(10.0, 20.0), (40.0, 20.0)} <= seen, seen
    summary = json.loads((tmp_path / "sim.out").read_text())
    v = summary["vehicles"]
    assert v["source"] == "px4-dds" and v["refused_reports"] == [2], v
    events = [(e["event"], e["uav"]) for e in v["events"]]
    assert events == [("lost", 0), ("back", 0)], v
    assert v["lost_steps"][0] >= 2, v
    # Detected within 1 s of the last report (the sim's log line against Cyclone's clock).
    lost_line = next(line for line in log_of(tmp_path, "sim").splitlines() if "vehicle lost" in line)
    assert 0.7 <= log_time(lost_line) - silent_from <= 1.0, (lost_line, silent_from)
    flagged = [m.step for m in metrics.samples if list(m.position_lost) == [True]]
    assert flagged, "no step's metrics flag the lost position"
    assert "holding at its last known position" in log_of(tmp_path, "gateway")
    # The gateway commanded PX4 all along, in NED about the start.
    assert setpoints.samples and all(math.isfinite(s.position[0]) for s in setpoints.samples)
    print(f"\nCyclone as PX4: poses {sorted(seen)}, lost at steps {flagged}, events {events}")
