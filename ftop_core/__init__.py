"""ftop_core: the f-TOP planner as a pure Python library (no ROS imports).

Subpackages, one concern each:

- :mod:`ftop_core.planning`: problem model, tour, exact bound, GKA, region SOCPs, splines,
  trajectories, transitions, the plan file;
- :mod:`ftop_core.simulation`: quadrotor model, geometric controller, flights;
- :mod:`ftop_core.evaluation`: baselines, scenarios, monitoring metrics, experiments, plots;
- :mod:`ftop_core.cli`: the ``ftop`` command.

The modules lived at the top level before they were grouped; ``import ftop_core.plan`` (and
every other old name in :data:`MOVED_MODULES`) still works and gives the very same module
object as its new name, so users' imports and monkeypatches are unchanged.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

__version__ = "0.1.0"

#: Old top-level module name -> its home since ftop_core was grouped into subpackages.
MOVED_MODULES: dict[str, str] = {
    **{name: f"planning.{name}" for name in (
        "bspline", "gka", "observability", "plan", "planfile", "problem", "region", "socp",
        "tour", "trajectory", "transition", "uncertainty",
    )},
    **{name: f"simulation.{name}" for name in ("quadrotor", "simulate")},
    **{name: f"evaluation.{name}" for name in (
        "baselines", "experiments", "monitoring", "plotting", "scenario",
    )},
    "sim_cli": "cli.simulation",
}


class _AliasLoader(importlib.abc.Loader):
    """Loads an old module name as the module at its new name (one module, two names)."""

    def __init__(self, target: str) -> None:
        self._target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return importlib.import_module(self._target)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the target module was executed when it was imported."""


class _MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Resolves ``ftop_core.<old name>`` to ``ftop_core.<subpackage>.<name>``."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        package, _, name = fullname.partition(".")
        if package != __name__ or name not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(
            fullname, _AliasLoader(f"{__name__}.{MOVED_MODULES[name]}")
        )


if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
    sys.meta_path.insert(0, _MovedModuleFinder())
