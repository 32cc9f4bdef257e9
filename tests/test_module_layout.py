"""ftop_core is grouped into subpackages; the old top-level module names still import."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import ftop_core


@pytest.mark.parametrize("old, new", sorted(ftop_core.MOVED_MODULES.items()))
def test_old_module_name_is_the_new_module(old: str, new: str) -> None:
    moved = importlib.import_module(f"ftop_core.{old}")
    assert moved is importlib.import_module(f"ftop_core.{new}")
    assert getattr(ftop_core, old) is moved


def test_old_from_imports_work_in_a_fresh_interpreter() -> None:
    code = (
        "from ftop_core.plan import plan, PlanOptions\n"
        "from ftop_core.problem import load_problem\n"
        "from ftop_core import bspline, sim_cli\n"
        "import ftop_core.planning.plan as new\n"
        "assert plan is new.plan and sim_cli.register\n"
        "import ftop_core.cli\n"
        "assert ftop_core.cli.main\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unknown_module_still_fails() -> None:
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("ftop_core.no_such_module")


def test_core_never_imports_ros() -> None:
    code = (
        "import sys, pkgutil, importlib, ftop_core\n"
        "for info in pkgutil.walk_packages(ftop_core.__path__, 'ftop_core.'):\n"
        "    if not info.name.endswith('__main__'):\n"
        "        importlib.import_module(info.name)\n"
        "ros = sorted(m for m in sys.modules if m.split('.')[0] in\n"
        "             ('rclpy', 'ftop_msgs', 'std_msgs', 'geometry_msgs', 'nav_msgs'))\n"
        "assert not ros, ros\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
