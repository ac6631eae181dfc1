"""ROS 2 launch file of the GLo node suite, for people who have ROS 2.

    ros2 launch launch_scripts/glo.launch.py uavs:=2 policy:=policies/glo_mappo_u2_v50.onnx

It starts the processes listed in ``nodes/glo-cli/suite.toml`` (the list ``glo mission`` has built
in, read here when the launch file runs): ``sim_node``, ``association_node`` and one
``gateway_node`` per UAV (respawned as suite.toml says: gateways after 1 s), all reading one
suite config file that this launch file writes from its
arguments. Topics are namespaced under ``namespace`` (``/uavN/pose``, ``/gains``, ...), the DDS
domain is ``ROS_DOMAIN_ID`` (or the ``domain_id`` argument) and ``/clock`` carries sim time, so
other nodes can run with ``use_sim_time:=true``.

Arguments (``ros2 launch ... --show-args``):
  uavs              number of UAVs U, one gateway node each (default 2)
  eds, seed         number of EDs and scenario seed (empty: the scenario's own)
  scenario          scenario TOML file (empty: defaults, or the ONNX policy's training scenario)
  policy            heuristic, random or PATH.onnx (default: the shipped policy)
  namespace         topic namespace (default /)
  domain_id         DDS domain (empty: ROS_DOMAIN_ID, else 0)
  realtime          true: pace steps at dt (default false: lock step, reproducible)
  mission_id        the mission's key, 1 to 16 hex digits (empty: a fresh random one, logged);
                    nodes ignore the samples of any other mission on the domain
  bin_dir           where the node binaries are (default: target/release of this checkout)
"""

import os
import secrets
import tempfile
import tomllib

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
# The suite description lives with its Rust launcher, which embeds it (nodes/glo-cli).
SUITE = os.path.join(ROOT, "nodes", "glo-cli", "suite.toml")

ARGUMENTS = [
    ("uavs", "2", "number of UAVs U: one gateway node each"),
    ("eds", "", "number of EDs V (empty: the scenario's)"),
    ("seed", "", "scenario seed (empty: the scenario's)"),
    ("scenario", "", "scenario TOML file (empty: defaults or the policy card's)"),
    ("policy", os.path.join(ROOT, "policies", "glo_mappo_u2_v50.onnx"), "heuristic, random or PATH.onnx"),
    ("namespace", "/", "topic namespace of the suite"),
    ("domain_id", "", "DDS domain id (empty: ROS_DOMAIN_ID, else 0)"),
    ("realtime", "false", "pace steps at dt instead of lock step"),
    ("mission_id", "", "mission key, 1 to 16 hex digits (empty: a fresh random one)"),
    ("bin_dir", os.path.join(ROOT, "target", "release"), "directory of sim_node, association_node, gateway_node"),
]


def _toml_str(s):
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def mission_id(values):
    """The mission id of the launch: the ``mission_id`` argument, else a fresh random one (kept in
    ``values`` so that every process of this launch gets the same)."""
    if not values.get("mission_id"):
        values["mission_id"] = secrets.token_hex(8)
    m = values["mission_id"].lower().removeprefix("0x")
    if not (1 <= len(m) <= 16 and all(c in "0123456789abcdef" for c in m)):
        raise ValueError(f"mission_id {values['mission_id']!r}: expected 1 to 16 hex digits")
    return m


def suite_config(values):
    """The suite config TOML (see ``sim_node --help``) for the launch arguments ``values``."""
    lines = ["[suite]"]
    if values["scenario"]:
        lines.append(f"scenario = {_toml_str(os.path.abspath(values['scenario']))}")
    if values["seed"]:
        lines.append(f"seed = {int(values['seed'])}")
    lines.append(f"namespace = {_toml_str(values['namespace'])}")
    if values["domain_id"]:
        lines.append(f"domain_id = {int(values['domain_id'])}")
    lines.append(f"realtime = {'true' if values['realtime'].lower() == 'true' else 'false'}")
    lines.append(f"mission_id = {_toml_str(mission_id(values))}")
    lines.append("[gateway]")
    policy = values["policy"]
    if policy.endswith(".onnx"):
        policy = os.path.abspath(policy)
    lines.append(f"policy = {_toml_str(policy)}")
    return "\n".join(lines) + "\n"


def respawn_options(node):
    """ExecuteProcess's respawn keyword arguments for one node of suite.toml (ROS 2 launch's own
    ``respawn``, ``respawn_delay``, ``respawn_max_retries``; empty for a node that does not
    respawn, whose exit then ends the launch as ``glo mission`` ends the suite)."""
    if not node.get("respawn", False):
        return {}
    out = {"respawn": True, "respawn_delay": float(node.get("respawn_delay", 0.0))}
    if node.get("respawn_max_retries", -1) != -1:
        out["respawn_max_retries"] = int(node["respawn_max_retries"])
    return out


def processes(values, config_path, uavs):
    """The (name, command, respawn options) of every process of suite.toml, as ``glo mission``
    plans them."""
    with open(SUITE, "rb") as f:
        spec = tomllib.load(f)
    out = []
    for node in spec["node"]:
        exe = os.path.join(values["bin_dir"], node["executable"])
        for u in range(uavs) if node.get("per_uav", False) else [None]:
            def sub(s):
                s = s.replace("{config}", config_path)
                return s.replace("{uav}", str(u)) if u is not None else s
            args = [sub(a) for a in node.get("args", [])]
            # The scenario size flags go to every node: they all compile the same scenario.
            for flag in ("uavs", "eds"):
                if values[flag]:
                    args += [f"--{flag}", str(int(values[flag]))]
            # A node's prefix (as ros2 launch's): the command it runs under, e.g. ip netns exec.
            out.append((sub(node["name"]), [sub(a) for a in node.get("prefix", [])] + [exe] + args,
                        respawn_options(node)))
    return out


def _launch(context):
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    run_dir = tempfile.mkdtemp(prefix="glo-launch-")
    config_path = os.path.join(run_dir, "suite_config.toml")
    with open(config_path, "w") as f:
        f.write(suite_config(values))
    return [
        ExecuteProcess(cmd=cmd, name=name, output="screen", **respawn)
        for name, cmd, respawn in processes(values, config_path, int(values["uavs"]))
    ]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=doc) for name, default, doc in ARGUMENTS]
        + [OpaqueFunction(function=_launch)]
    )
