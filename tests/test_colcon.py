"""The repository builds as a ROS user builds it: colcon (from PyPI) in a workspace.

The clone sits under `<ws>/src/ftop`. colcon stops crawling at a directory that is a package,
so both paths are named (README, "ROS 2"); the result must have the executables where
`ros2 run ftop_ros ...` looks (`install/ftop_ros/lib/ftop_ros/`) and the generated ftop_msgs.
The underlay is this venv (an ament prefix with the ROS wheels), as /opt/ros/jazzy would be.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ros_helpers import child_env

REPOSITORY = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
IGNORED = shutil.ignore_patterns(
    ".git", ".venv*", "build", "install", "log", "__pycache__", "*.egg-info", ".hypothesis",
    ".pytest_cache", ".ruff_cache", "results",
)
BUILD_TIMEOUT = 900  # s: CMake + rosidl generation of ftop_msgs on 2 slow cores


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    if shutil.which("colcon", path=str(VENV_BIN)) is None:
        pytest.fail("colcon is not installed in the venv (requirements-dev.txt)")
    root = tmp_path_factory.mktemp("colcon_ws")
    shutil.copytree(REPOSITORY, root / "src" / "ftop", ignore=IGNORED)
    return root


def colcon_env():
    env = child_env()
    prefix = str(Path(sys.prefix))
    env["PATH"] = f"{VENV_BIN}:{env.get('PATH', '')}"
    env["AMENT_PREFIX_PATH"] = prefix
    env["CMAKE_PREFIX_PATH"] = prefix
    env["VIRTUAL_ENV"] = prefix
    env.pop("COLCON_DEFAULTS_FILE", None)
    env["COLCON_HOME"] = str(Path(env.get("TMPDIR", "/tmp")) / "ftop-colcon-home-unused")
    return env


def colcon(workspace, *args, timeout=120):
    command = [str(VENV_BIN / "colcon"), "--log-base", str(workspace / "log"), *args]
    result = subprocess.run(command, cwd=workspace, env=colcon_env(), capture_output=True,
                            text=True, timeout=timeout)
    assert result.returncode == 0, f"{command} failed:\n{result.stdout[-6000:]}\n{result.stderr}"
    return result.stdout


def test_a_plain_crawl_stops_at_the_root_package(workspace):
    # The fact that makes the documented command necessary.
    assert colcon(workspace, "list", "--names-only").split() == ["ftop_ros"]


def test_the_documented_paths_find_both_packages(workspace):
    names = colcon(workspace, "list", "--names-only", "--base-paths", "src/ftop",
                   "src/ftop/msg_defs").split()
    assert sorted(names) == ["ftop_msgs", "ftop_ros"]
    order = colcon(workspace, "list", "--names-only", "--topological-order", "--base-paths",
                   "src/ftop", "src/ftop/msg_defs").split()
    assert order == ["ftop_msgs", "ftop_ros"]  # ftop_ros depends on ftop_msgs


def test_colcon_build_installs_both_packages_where_ros2_run_looks(workspace):
    colcon(
        workspace, "build", "--base-paths", "src/ftop", "src/ftop/msg_defs",
        "--event-handlers", "console_cohesion+",
        "--cmake-args", "-G", "Ninja", "-DBUILD_TESTING=OFF",
        f"-DPython3_EXECUTABLE={sys.executable}",
        timeout=BUILD_TIMEOUT,
    )
    install = workspace / "install"
    for executable in ("planner_node", "estimator_node", "synthetic_field", "sitl_vehicle", "ftop"):
        path = install / "ftop_ros" / "lib" / "ftop_ros" / executable
        assert path.is_file() and path.stat().st_mode & 0o111, path
    share = install / "ftop_ros" / "share" / "ftop_ros"
    for relative in ("package.xml", "config/planner.yaml", "launch/planner.launch.py",
                     "config/estimator.yaml", "launch/estimator.launch.py",
                     "config/scenarios/paper_80.yaml"):
        assert (share / relative).is_file(), relative
    index = install / "ftop_ros" / "share" / "ament_index" / "resource_index" / "packages"
    assert (index / "ftop_ros").is_file()
    messages = install / "ftop_msgs" / "share" / "ftop_msgs" / "msg"
    for name in ("PointOfInterest", "PoiArray", "Trajectory", "TrajectorySegment",
                 "PlannerStatus"):
        assert (messages / f"{name}.msg").is_file(), name
    generated = list((install / "ftop_msgs").glob("lib/python3*/site-packages/ftop_msgs/msg"))
    assert generated and (generated[0] / "_trajectory.py").is_file()
