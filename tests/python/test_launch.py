"""launch_scripts/glo.launch.py, the ROS 2 launch file, without ROS 2: the `launch` package is
stood in by minimal fakes that record what the file asks for, and the processes it would start
are then started here and fly a mission that must equal `glo episode`."""

import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
import types

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GLO = os.path.join(ROOT, "target", "release", "glo")


class _Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    values = {}

    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


def load_launch_file():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = type("DeclareLaunchArgument", (_Action,), {})
    actions.ExecuteProcess = type("ExecuteProcess", (_Action,), {})
    actions.OpaqueFunction = type("OpaqueFunction", (_Action,), {})
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = _LaunchConfiguration
    sys.modules.update({"launch": launch, "launch.actions": actions, "launch.substitutions": subs})
    spec = importlib.util.spec_from_file_location("glo_launch", os.path.join(ROOT, "launch_scripts", "glo.launch.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def launch(overrides):
    mod = load_launch_file()
    desc = mod.generate_launch_description()
    declared = {a.args[0]: a.kwargs["default_value"] for a in desc if type(a).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [a for a in desc if type(a).__name__ == "OpaqueFunction"]
    context = dict(declared, **overrides)
    return declared, opaque.kwargs["function"](context)


def test_the_launch_file_declares_its_arguments_and_one_gateway_per_uav():
    declared, procs = launch({"uavs": "3", "policy": "heuristic", "domain_id": "121"})
    assert {"uavs", "eds", "seed", "scenario", "policy", "namespace", "domain_id", "realtime"} <= set(declared)
    assert declared["policy"].endswith("policies/glo_mappo_u2_v50.onnx")
    names = [p.kwargs["name"] for p in procs]
    assert names == ["sim", "association", "gateway_0", "gateway_1", "gateway_2"]
    cmds = [p.kwargs["cmd"] for p in procs]
    # Respawn as suite.toml says, in ROS 2 launch's own keywords: the gateways after 1 s, the sim
    # and the association node never.
    respawn = [{k: p.kwargs[k] for k in ("respawn", "respawn_delay", "respawn_max_retries") if k in p.kwargs} for p in procs]
    assert respawn == [{}, {}] + [{"respawn": True, "respawn_delay": 1.0}] * 3
    mod = load_launch_file()
    assert mod.respawn_options({"respawn": True, "respawn_delay": 2, "respawn_max_retries": 3}) == {
        "respawn": True, "respawn_delay": 2.0, "respawn_max_retries": 3}
    assert mod.respawn_options({"respawn": False}) == {}
    assert [os.path.basename(c[0]) for c in cmds] == ["sim_node", "association_node"] + ["gateway_node"] * 3
    for k, c in enumerate(cmds[2:]):
        assert c[c.index("--uav") + 1] == str(k)
    config = cmds[0][cmds[0].index("--config") + 1]
    assert all(c[c.index("--config") + 1] == config for c in cmds)
    with open(config, "rb") as f:
        cfg = tomllib.load(f)
    # A fresh mission id per launch, the same for every process.
    mission = cfg["suite"].pop("mission_id")
    assert len(mission) == 16 and int(mission, 16) >= 0, mission
    assert cfg == {"suite": {"namespace": "/", "domain_id": 121, "realtime": False}, "gateway": {"policy": "heuristic"}}
    _, again = launch({"uavs": "3", "policy": "heuristic", "domain_id": "121"})
    with open(again[0].kwargs["cmd"][again[0].kwargs["cmd"].index("--config") + 1], "rb") as f:
        assert tomllib.load(f)["suite"]["mission_id"] != mission
    _, fixed = launch({"uavs": "3", "policy": "heuristic", "domain_id": "121", "mission_id": "0xABC"})
    with open(fixed[0].kwargs["cmd"][fixed[0].kwargs["cmd"].index("--config") + 1], "rb") as f:
        assert tomllib.load(f)["suite"]["mission_id"] == "abc"


def close(a, b, path="summary"):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=0.0), f"{path}: {a} vs {b}"
    else:
        assert a == b, path


def test_the_processes_it_starts_fly_the_mission_of_glo_episode():
    policy = os.path.join(ROOT, "policies", "glo_mappo_u2_v50.onnx")
    _, procs = launch({"policy": policy, "seed": "233", "domain_id": "122"})
    env = dict(os.environ, RUST_LOG="warn")
    env.pop("ROS_DOMAIN_ID", None)
    started = []
    try:
        for p in procs[1:]:
            started.append(subprocess.Popen(p.kwargs["cmd"], env=env, stderr=subprocess.DEVNULL))
        sim = subprocess.run(procs[0].kwargs["cmd"], env=env, capture_output=True, text=True, timeout=120)
    finally:
        for p in started:
            p.send_signal(signal.SIGINT)
        for p in started:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    assert sim.returncode == 0, sim.stderr
    mission = json.loads(sim.stdout)
    assert all(p.returncode == 0 for p in started), [p.returncode for p in started]
    episode = json.loads(subprocess.run(
        [GLO, "episode", "--json", "--policy", policy, "--seed", "233"],
        cwd=ROOT, check=True, capture_output=True, text=True).stdout)
    for k in ("policy", "episodes"):
        episode.pop(k)
    with open(procs[0].kwargs["cmd"][procs[0].kwargs["cmd"].index("--config") + 1], "rb") as f:
        assert mission.pop("mission") == tomllib.load(f)["suite"]["mission_id"]
    assert mission.pop("dropped") == {}
    assert mission.pop("gateways") == {"up_steps": [400, 400], "events": []}
    close(mission, episode)
    assert mission["steps"] == 400 and mission["uavs"] == 2
