"""Documentation and configuration cannot drift from the nodes: checked against the running nodes.

The interface tables (docs/interfaces.md and the README's summary) are regenerated from the
installed nodes, started as processes and asked over ROS what they offer; the launch files, the
parameter files and the RViz configuration may only name executables, parameters and topics
that exist.
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest
import yaml

from ftop_ros.introspect import (
    NODES,
    README_BEGIN,
    README_END,
    introspect_node,
    markdown,
    summary_table,
)

REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def interfaces():
    return {spec.name: introspect_node(spec, dict(os.environ)) for spec in NODES}


def regenerate_hint() -> str:
    return ("regenerate with `tests/in_private_netns.sh .venv/bin/python -m ftop_ros.introspect "
            "--write` from the repository root after `make install`")


def test_docs_interface_tables_are_the_running_nodes(interfaces):
    expected = markdown(list(interfaces.values()))
    assert (REPOSITORY / "docs" / "interfaces.md").read_text() == expected, regenerate_hint()


def test_readme_summary_table_is_the_running_nodes(interfaces):
    readme = (REPOSITORY / "README.md").read_text()
    start, end = readme.index(README_BEGIN) + len(README_BEGIN), readme.index(README_END)
    assert readme[start:end] == "\n" + summary_table(list(interfaces.values())), regenerate_hint()


def declared(interfaces, node: str) -> set[str]:
    return {p["name"] for p in interfaces[node].parameters} | {"use_sim_time"}


def console_scripts() -> set[str]:
    text = (REPOSITORY / "setup.py").read_text()
    return set(re.findall(r'"([a-z_]+) = ftop_[a-z_]+\.[a-z_.]+:main"', text))


def launch_nodes(path: Path) -> list[tuple[str, set[str]]]:
    """(executable, literal parameter keys) of every ftop node a launch file starts."""
    tree = ast.parse(path.read_text())
    found = []
    for call in ast.walk(tree):
        if not isinstance(call, ast.Call):
            continue
        keywords = {k.arg: k.value for k in call.keywords}
        name = getattr(call.func, "id", getattr(call.func, "attr", ""))
        executable = None
        if name == "Node" and isinstance(keywords.get("package"), ast.Constant):
            if (keywords["package"].value != "ftop_ros"
                    or not isinstance(keywords.get("executable"), ast.Constant)):
                continue  # another package's node, or a helper's Node(executable=name)
            executable = keywords["executable"].value
            parameters = keywords.get("parameters")
        elif name == "node" and call.args and isinstance(call.args[0], ast.Constant):
            executable = call.args[0].value  # the demo launch file's helper
            parameters = call.args[1] if len(call.args) > 1 else None
        else:
            continue
        keys = set()
        for item in ast.walk(parameters) if parameters is not None else ():
            if isinstance(item, ast.Dict):
                keys |= {k.value for k in item.keys if isinstance(k, ast.Constant)}
        found.append((executable, keys))
    return found


@pytest.mark.parametrize("path", sorted((REPOSITORY / "launch").glob("*.launch.py")),
                         ids=lambda p: p.name)
def test_launch_files_start_installed_nodes_with_declared_parameters(path, interfaces):
    nodes = launch_nodes(path)
    assert nodes, f"{path.name} starts no ftop node"
    scripts = console_scripts()
    for executable, keys in nodes:
        assert executable in scripts, f"{path.name}: {executable} is not a console script"
        unknown = keys - declared(interfaces, executable)
        assert not unknown, f"{path.name}: {executable} has no parameters {sorted(unknown)}"
    for parts in re.findall(r'"config", ((?:"[a-z_.]+"(?:, )?)+)\)', path.read_text()):
        relative = Path("config", *re.findall(r'"([a-z_.]+)"', parts))
        assert (REPOSITORY / relative).exists(), f"{path.name}: {relative} missing"


def parameter_files() -> list[Path]:
    return sorted(p for p in (REPOSITORY / "config").glob("*.yaml")
                  if "ros__parameters" in p.read_text())


@pytest.mark.parametrize("path", parameter_files(), ids=lambda p: p.name)
def test_parameter_files_set_only_declared_parameters(path, interfaces):
    data = yaml.safe_load(path.read_text())
    for key, section in data.items():
        targets = [name for name in interfaces if key.split("/")[-1] in (name, "**")]
        assert targets, f"{path.name}: section {key!r} names no ftop node"
        names = set(section["ros__parameters"])
        known = set().union(*(declared(interfaces, t) for t in targets))
        assert not names - known, f"{path.name}: {key}: undeclared {sorted(names - known)}"


def test_demo_nodes_are_the_demo_launch_nodes():
    """ftop_demo and launch/demo.launch.py start the same nodes with config/demo.yaml."""
    demo = yaml.safe_load((REPOSITORY / "config" / "demo.yaml").read_text())
    launched = {executable for executable, _ in
                launch_nodes(REPOSITORY / "launch" / "demo.launch.py")}
    assert launched == set(demo)
    source = (REPOSITORY / "ftop_ros" / "demo.py").read_text()
    for node in demo:
        assert f'"{node}"' in source, f"ftop_demo does not start {node}"


def test_rviz_config_shows_topics_the_nodes_publish(interfaces):
    config = yaml.safe_load((REPOSITORY / "config" / "ftop.rviz").read_text())
    published = {row["topic"]: row for node in interfaces.values() for row in node.publishers}
    displays = [d for d in config["Visualization Manager"]["Displays"] if "Topic" in d]
    assert len(displays) >= 4
    for display in displays:
        topic = display["Topic"]["Value"].lstrip("/")
        assert topic in published, f"RViz shows {topic}, which no node publishes"
        latched = "transient local" in published[topic]["qos"]
        wants_latched = display["Topic"]["Durability Policy"] == "Transient Local"
        assert latched or not wants_latched, f"RViz asks {topic} for transient local"
