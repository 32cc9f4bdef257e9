"""The interface tables of the documentation, read from the running nodes themselves.

Each node is started as a real process (its console script) and asked over ROS what it offers:
its parameters (``describe_parameters`` and ``get_parameters``: type, default, range,
description, read-only), its publishers and subscriptions (graph introspection: topic, type,
and the reliability / durability it offers or asks for) and its services. The tables in
``docs/interfaces.md`` and the summary table of the README are generated from that (``python -m
ftop_ros.introspect --write``), and a test regenerates them and compares, so documentation and
code cannot drift apart.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["NodeInterface", "NODES", "introspect_node", "markdown", "summary_table", "main"]

#: ROS infrastructure every node has; left out of the tables.
_STANDARD_TOPICS = {"/rosout", "/parameter_events"}
_STANDARD_SERVICE_SUFFIXES = (
    "/describe_parameters", "/get_parameter_types", "/get_parameters", "/list_parameters",
    "/set_parameters", "/set_parameters_atomically", "/get_type_description",
)
_STANDARD_PARAMETERS = {"use_sim_time", "start_type_description_service"}
#: Nodes are started in this namespace, so that relative names (shown without it) and absolute
#: ones (shown with their leading slash) can be told apart.
NAMESPACE = "/ftop_introspected"


@dataclass(frozen=True)
class NodeSpec:
    """A node to document: executable, node name, and arguments it needs to start."""

    executable: str
    name: str
    arguments: tuple[str, ...] = ()
    summary: str = ""


#: The nodes of ftop_ros, in data-flow order. Arguments only where a node needs one to start.
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("planner_node", "planner_node", (),
             "Plans the monitoring trajectory from the POIs and the limits; replans when they "
             "change."),
    NodeSpec("tracker_node", "tracker_node", (),
             "Flies the trajectory over MAVLink (ArduPilot GUIDED, PX4 OFFBOARD) and publishes "
             "the vehicle's state."),
    NodeSpec("estimator_node", "estimator_node", (),
             "The per-POI Kalman filter, kept current from the vehicle's pose and the "
             "measurements."),
    NodeSpec("synthetic_field", "synthetic_field", (),
             "A simulated phenomenon: noisy measurements at the sample instants in a region, "
             "and its truth."),
    NodeSpec("sitl_vehicle", "sitl_vehicle", (),
             "ftop's simulated MAVLink vehicle (a stand-in for an ArduCopter or PX4 SITL), "
             "publishing its true pose."),
    NodeSpec("recorder_node", "recorder_node", (),
             "The flight record: every mission topic into a rosbag2 directory with MCAP "
             "storage."),
)


@dataclass
class NodeInterface:
    """What one running node offers (plain data)."""

    name: str
    summary: str
    parameters: list[dict[str, Any]] = field(default_factory=list)
    publishers: list[dict[str, str]] = field(default_factory=list)
    subscriptions: list[dict[str, str]] = field(default_factory=list)
    services: list[dict[str, str]] = field(default_factory=list)


def _parameter_rows(node: Any, client_name: str, executor: Any) -> list[dict[str, Any]]:
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, client_name)
    if not client.wait_for_services(timeout_sec=20.0):
        raise RuntimeError(f"{client_name}: parameter services did not appear")

    def call(future: Any) -> Any:
        executor.spin_until_future_complete(future, timeout_sec=20.0)
        if not future.done():
            raise RuntimeError(f"{client_name}: parameter call timed out")
        return future.result()

    names = sorted(
        n for n in call(client.list_parameters()).result.names if n not in _STANDARD_PARAMETERS
    )
    descriptors = call(client.describe_parameters(names)).descriptors
    values = call(client.get_parameters(names)).values
    type_names = {
        ParameterType.PARAMETER_BOOL: "bool", ParameterType.PARAMETER_INTEGER: "int",
        ParameterType.PARAMETER_DOUBLE: "double", ParameterType.PARAMETER_STRING: "string",
        ParameterType.PARAMETER_STRING_ARRAY: "string[]",
        ParameterType.PARAMETER_DOUBLE_ARRAY: "double[]",
        ParameterType.PARAMETER_INTEGER_ARRAY: "int[]",
    }
    rows = []
    for name, descriptor, value in zip(names, descriptors, values, strict=True):
        value_range = ""
        if descriptor.floating_point_range:
            r = descriptor.floating_point_range[0]
            value_range = f"{r.from_value:g} .. {r.to_value:g}"
        elif descriptor.integer_range:
            r = descriptor.integer_range[0]
            value_range = f"{r.from_value} .. {r.to_value}"
        rows.append({
            "name": name,
            "type": type_names.get(descriptor.type, str(descriptor.type)),
            "default": parameter_value_to_python(value),
            "range": value_range,
            "read_only": bool(descriptor.read_only),
            "description": " ".join(descriptor.description.split()),
        })
    return rows


def _qos_text(info: Any) -> str:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    profile = info.qos_profile
    reliability = {ReliabilityPolicy.RELIABLE: "reliable",
                   ReliabilityPolicy.BEST_EFFORT: "best effort"}.get(profile.reliability, "?")
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: "transient local",
                  DurabilityPolicy.VOLATILE: "volatile"}.get(profile.durability, "?")
    return f"{reliability}, {durability}"


def _shown(name: str) -> str:
    """A relative name without the introspection namespace; an absolute one as it is."""
    prefix = NAMESPACE + "/"
    return name[len(prefix):] if name.startswith(prefix) else name


def _endpoint_rows(node: Any, pairs: Sequence[tuple[str, list[str]]], target: str,
                   publishers: bool) -> list[dict[str, str]]:
    rows = []
    for topic, types in sorted(pairs, key=lambda pair: _shown(pair[0])):
        if topic in _STANDARD_TOPICS:
            continue
        infos = (node.get_publishers_info_by_topic(topic) if publishers
                 else node.get_subscriptions_info_by_topic(topic))
        mine = [i for i in infos if i.node_name == target and i.node_namespace == NAMESPACE]
        rows.append({
            "topic": _shown(topic),
            "type": ", ".join(t.replace("/msg/", "/") for t in types),
            "qos": _qos_text(mine[0]) if mine else "",
        })
    return rows


def introspect_node(spec: NodeSpec, environment: dict[str, str] | None = None,
                    timeout: float = 30.0) -> NodeInterface:
    """Start ``spec``'s executable, read its interfaces over ROS, stop it."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    executable = spec.executable
    local = Path(sys.executable).parent / executable
    command = [str(local) if local.exists() else executable, *spec.arguments,
               "--ros-args", "-r", f"__ns:={NAMESPACE}"]
    scratch = tempfile.TemporaryDirectory(prefix="ftop-introspect-")  # what a node writes
    process = subprocess.Popen(command, env=environment, stdin=subprocess.DEVNULL,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               cwd=scratch.name)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("ftop_introspect", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        while (spec.name, NAMESPACE) not in node.get_node_names_and_namespaces():
            if process.poll() is not None:
                raise RuntimeError(f"{executable} exited with {process.returncode}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{executable}: node {spec.name} did not appear")
            executor.spin_once(timeout_sec=0.1)
        interface = NodeInterface(spec.name, spec.summary)
        interface.parameters = _parameter_rows(node, f"{NAMESPACE}/{spec.name}", executor)
        # endpoints appear one by one after discovery: wait until two reads agree
        previous = None
        while True:
            executor.spin_once(timeout_sec=0.5)
            current = (
                node.get_publisher_names_and_types_by_node(spec.name, NAMESPACE),
                node.get_subscriber_names_and_types_by_node(spec.name, NAMESPACE),
                node.get_service_names_and_types_by_node(spec.name, NAMESPACE),
            )
            if current == previous or time.monotonic() > deadline:
                break
            previous = current
        publishers, subscriptions, services = current
        interface.publishers = _endpoint_rows(node, publishers, spec.name, True)
        interface.subscriptions = _endpoint_rows(node, subscriptions, spec.name, False)
        interface.services = [
            {"service": _shown(name), "type": ", ".join(t.replace("/srv/", "/") for t in types)}
            for name, types in sorted(services, key=lambda pair: _shown(pair[0]))
            if not name.endswith(_STANDARD_SERVICE_SUFFIXES)
        ]
        node.destroy_node()
        return interface
    finally:
        context.try_shutdown()
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        scratch.cleanup()


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = f"{value:g}"
        if not any(c in text for c in ".einf"):
            text += ".0"  # a double stays recognisable as one (ROS does not convert 10 to 10.0)
    elif isinstance(value, str):
        text = f"`{value}`" if value else '`""`'
    else:
        text = str(value)
    return text.replace("|", "\\|")


def markdown(interfaces: Sequence[NodeInterface]) -> str:
    """The interface tables of every node, as Markdown."""
    lines = [
        "# Node interfaces (generated)",
        "",
        "Generated from the running nodes by `python -m ftop_ros.introspect --write`; a test",
        "(`tests/test_interfaces_doc.py`) regenerates it and fails if it differs. Names without a",
        "leading slash are relative (a namespace per vehicle prefixes them); `/diagnostics` is",
        "absolute, as is the ROS convention. QoS is what each node offers (publishers) or asks",
        "for (subscriptions); depth is not visible from outside a node and is in each node's",
        "module docstring.",
        "",
    ]
    for node in interfaces:
        lines += [f"## {node.name}", "", node.summary, ""]
        if node.parameters:
            lines += ["| parameter | type | default | range | description |",
                      "| --- | --- | --- | --- | --- |"]
            for p in node.parameters:
                note = " (read-only)" if p["read_only"] else ""
                lines.append(f"| `{p['name']}` | {p['type']} | {_cell(p['default'])} | "
                             f"{p['range']} | {_cell(p['description'])[1:-1]}{note} |")
            lines.append("")
        rows = ([("publishes", r) for r in node.publishers]
                + [("subscribes", r) for r in node.subscriptions])
        if rows:
            lines += ["| direction | topic | type | QoS |", "| --- | --- | --- | --- |"]
            lines += [f"| {d} | `{r['topic']}` | {r['type']} | {r['qos']} |" for d, r in rows]
            lines.append("")
        if node.services:
            lines += ["| service | type |", "| --- | --- |"]
            lines += [f"| `{s['service']}` | {s['type']} |" for s in node.services]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def summary_table(interfaces: Sequence[NodeInterface]) -> str:
    """One row per node: what it subscribes to and publishes (types), its services."""

    def listing(rows: Sequence[dict[str, str]], key: str) -> str:
        return "<br>".join(f"`{r[key]}` ({r['type']})" for r in rows) or "-"

    lines = ["| node | subscribes | publishes | services |", "| --- | --- | --- | --- |"]
    for node in interfaces:
        lines.append(f"| `{node.name}` | {listing(node.subscriptions, 'topic')} | "
                     f"{listing(node.publishers, 'topic')} | {listing(node.services, 'service')} |")
    return "\n".join(lines) + "\n"


DOC_PATH = Path("docs") / "interfaces.md"
README_PATH = Path("README.md")
README_BEGIN = "<!-- interfaces:begin (generated: python -m ftop_ros.introspect --write) -->"
README_END = "<!-- interfaces:end -->"


def with_summary(readme: str, table: str) -> str:
    """``readme`` with the text between the interface markers replaced by ``table``."""
    start, end = readme.index(README_BEGIN) + len(README_BEGIN), readme.index(README_END)
    return readme[:start] + "\n" + table + readme[end:]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ftop_ros.introspect [--write]``: print, or write the docs and README table."""
    parser = argparse.ArgumentParser(prog="python -m ftop_ros.introspect",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true",
                        help=f"write {DOC_PATH} and the table of {README_PATH} (run from the "
                             "repository root)")
    args = parser.parse_args(argv)
    interfaces = [introspect_node(spec, dict(os.environ)) for spec in NODES]
    text = markdown(interfaces)
    if args.write:
        DOC_PATH.write_text(text, encoding="utf-8")
        README_PATH.write_text(with_summary(README_PATH.read_text(encoding="utf-8"),
                                            summary_table(interfaces)), encoding="utf-8")
        print(f"wrote {DOC_PATH} and the table in {README_PATH}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
