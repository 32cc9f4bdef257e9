"""The result of planning (:class:`Plan`) and its JSON file format (``plan.json``).

plan.json (keys are a contract; more may be added)::

    {"format": "ftop.plan", "version": 1, "method": "ftop",
     "loop_time": s, "max_variance": ..., "order": [ids in visit order],
     "pois": [{"id", "observations", "peak_variance", "dwell": [t_in, t_out]}],   # problem order
     "trajectory": {...}, "limits": {"v_max", "a_max", "j_max"}, "sampling_rate_hz": f_s,
     "cruise_speed": m/s, "link_speeds": [m/s per link in visit order],
     "slowdowns": [{"poi", "speed", "reason"}], "stats": {...}}

``cruise_speed`` is the fastest speed a link is flown at (at most v_max); ``link_speeds[k]`` is
the speed of the straight link from ``order[k]`` to ``order[k + 1]`` (cyclic); ``slowdowns``
names every POI whose region forced its links in and out below the speed the planner chose
(a disc too small or a turn too sharp to fly at that speed), with the speed and why.

With zones in the problem, ``stats.zones`` has ``clearance_m``, ``clearance_min_m`` (the
smallest distance of the densely sampled loop to any zone boundary, and ``nearest_zone``),
``detour_links`` (links bent around zones: bspline segments without a POI), ``shrunk_discs``
(POIs flown in a smaller free disc), ``loop_time_s`` and ``loop_time_without_zones_s`` /
``max_variance_without_zones`` (the same problem planned as if there were no zones).

``trajectory`` is :meth:`.trajectory.Trajectory.to_dict`; times are seconds from the
loop start, positions metres ENU.

With an endurance in the problem (sorties from a base), plan.json also has ``mission``
(:meth:`.sorties.SortiePlan.to_dict`): the base and its hover point, ``passes`` of the loop per
sortie, ``rejoin_loop_time`` / ``leave_loop_time``, the flights ``from_base`` / ``to_base``
(bspline segments from 0), ``turnaround``, ``cycle_period``, a ``schedule`` of the four phases,
per POI ``cycle_peak_variance``, ``max_variance`` (the exact bound over the whole cycle) and
``continuous_max_variance`` (the loop's, as the top-level ``max_variance``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PlanFormatError
from ..fileio import read_text, write_text_atomic
from .sorties import SortiePlan, sortie_plan_from_dict
from .trajectory import Trajectory, TrajectoryFormatError

__all__ = ["Plan", "PLAN_FORMAT_VERSION", "Slowdown", "plan_to_dict", "plan_from_dict",
           "save_plan", "load_plan", "zone_summary"]

PLAN_FORMAT_VERSION = 1


@dataclass(frozen=True)
class Slowdown:
    """Links into and out of the region of POI ``poi_id`` flown at ``speed`` (m/s), and why."""

    poi_id: str
    speed: float
    reason: str


@dataclass(frozen=True)
class Plan:
    """A planned monitoring loop.

    Attributes:
        method: "ftop", "constant", "linear" or "gka2019".
        trajectory: the periodic trajectory (period = ``loop_time``).
        poi_ids: POI ids in problem order; the arrays below follow it.
        order: POI ids in visit order.
        observations: (N,) observations per loop each POI is planned to get (d_i).
        peak_variance: (N,) steady-state peak variance of each POI (the bound).
        max_variance: max of ``peak_variance``.
        loop_time: loop period, s.
        v_max, a_max, j_max: limits the plan was made with (m/s, m/s^2, m/s^3 or None).
        sampling_rate: f_s, Hz.
        stats: solver statistics (JSON-friendly values).
        cruise_speed: fastest link speed flown, m/s (None: not recorded, e.g. baselines).
        link_speeds: speed of each link in visit order (link k leaves ``order[k]``), m/s.
        slowdowns: POIs whose regions forced slower links (see :class:`Slowdown`).
        sorties: the mission cycle when the problem has an endurance (flights to and from a
            base, battery swaps; its exact bound over the cycle), else None. ``max_variance``
            and ``peak_variance`` stay the continuous loop's.
    """

    method: str
    trajectory: Trajectory
    poi_ids: tuple[str, ...]
    order: tuple[str, ...]
    observations: np.ndarray
    peak_variance: np.ndarray
    max_variance: float
    loop_time: float
    v_max: float
    a_max: float | None
    j_max: float | None
    sampling_rate: float
    stats: Mapping[str, Any] = field(default_factory=dict)
    cruise_speed: float | None = None
    link_speeds: tuple[float, ...] = ()
    slowdowns: tuple[Slowdown, ...] = ()
    sorties: SortiePlan | None = None

    @cached_property
    def flown_trajectory(self) -> Trajectory:
        """What a vehicle flies: the loop, or with sorties the whole mission cycle (period C)."""
        if self.sorties is None:
            return self.trajectory
        return self.sorties.cycle_trajectory(self.trajectory)

    @property
    def cruise_note(self) -> str:
        """One line on the speeds actually flown, e.g. for the ``ftop plan`` summary.

        ``"cruise 16 m/s"``; ``"cruise 17.1 m/s (v_max 24 m/s)"``; with slowdowns also
        ``"; slower links for 'p3' at 3.2 m/s (why)"`` for the first few POIs that forced them.
        """
        note = self.speed_note
        if self.slowdowns:
            note += f" ({self.slowdowns[0].reason})"
        return note

    @property
    def speed_note(self) -> str:
        """:attr:`cruise_note` without the reason (a plot title)."""
        if self.cruise_speed is None:
            return f"v_max {self.v_max:g} m/s"
        note = f"cruise {self.cruise_speed:.3g} m/s"
        if self.cruise_speed < self.v_max * (1.0 - 1e-9):
            note += f" (v_max {self.v_max:g} m/s)"
        if self.slowdowns:
            shown = ", ".join(f"{s.poi_id!r} at {s.speed:.3g} m/s" for s in self.slowdowns[:3])
            more = len(self.slowdowns) - 3
            note += f"; slower links for {shown}" + (f" and {more} more" if more > 0 else "")
        return note


def _json_value(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_json_value(v) for v in value.tolist()]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        number = float(value)
        return number if math.isfinite(number) else None
    return value


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """plan.json content (see module docstring)."""
    dwell = plan.trajectory.dwell
    return {
        "format": "ftop.plan",
        "version": PLAN_FORMAT_VERSION,
        "method": plan.method,
        "loop_time": float(plan.loop_time),
        "max_variance": _json_value(plan.max_variance),
        "order": list(plan.order),
        "pois": [
            {
                "id": poi_id,
                "observations": int(plan.observations[index]),
                "peak_variance": _json_value(plan.peak_variance[index]),
                "dwell": [float(x) for x in dwell[poi_id]] if poi_id in dwell else None,
            }
            for index, poi_id in enumerate(plan.poi_ids)
        ],
        "trajectory": plan.trajectory.to_dict(),
        "limits": {"v_max": plan.v_max, "a_max": plan.a_max, "j_max": plan.j_max},
        "sampling_rate_hz": plan.sampling_rate,
        "cruise_speed": _json_value(plan.cruise_speed),
        "link_speeds": [float(x) for x in plan.link_speeds],
        "slowdowns": [{"poi": s.poi_id, "speed": float(s.speed), "reason": s.reason}
                      for s in plan.slowdowns],
        "stats": _json_value(dict(plan.stats)),
        **({"mission": _json_value(plan.sorties.to_dict())} if plan.sorties is not None
           else {}),
    }


def plan_from_dict(data: Any) -> Plan:
    """Rebuild a :class:`Plan`; raises :class:`PlanFormatError` on anything unexpected."""
    if not isinstance(data, Mapping) or data.get("format") != "ftop.plan":
        raise PlanFormatError("not an ftop plan (missing \"format\": \"ftop.plan\")")
    if "trajectory" not in data and isinstance(data.get("vehicles"), list):
        raise PlanFormatError(
            f"a plan for a fleet of {len(data['vehicles'])} vehicles, not for one: each entry "
            "of its \"vehicles\" is one vehicle's plan (ftop_core.planning.fleet."
            "load_fleet_plan)")
    if data.get("version") != PLAN_FORMAT_VERSION:
        raise PlanFormatError(
            f"plan format version {data.get('version')!r} is not supported "
            f"(this ftop reads version {PLAN_FORMAT_VERSION}); re-run ftop plan"
        )
    try:
        trajectory = Trajectory.from_dict(data["trajectory"])
        pois = data["pois"]
        limits = data["limits"]
        peaks = np.array(
            [math.inf if p["peak_variance"] is None else float(p["peak_variance"]) for p in pois]
        )
        max_variance = math.inf if data["max_variance"] is None else float(data["max_variance"])
        return Plan(
            method=str(data["method"]),
            trajectory=trajectory,
            poi_ids=tuple(str(p["id"]) for p in pois),
            order=tuple(str(x) for x in data["order"]),
            observations=np.array([int(p["observations"]) for p in pois], dtype=np.int64),
            peak_variance=peaks,
            max_variance=max_variance,
            loop_time=float(data["loop_time"]),
            v_max=float(limits["v_max"]),
            a_max=None if limits.get("a_max") is None else float(limits["a_max"]),
            j_max=None if limits.get("j_max") is None else float(limits["j_max"]),
            sampling_rate=float(data["sampling_rate_hz"]),
            stats=dict(data.get("stats", {})),
            cruise_speed=(None if data.get("cruise_speed") is None
                          else float(data["cruise_speed"])),
            link_speeds=tuple(float(x) for x in data.get("link_speeds", ())),
            slowdowns=tuple(Slowdown(str(s["poi"]), float(s["speed"]), str(s["reason"]))
                            for s in data.get("slowdowns", ())),
            sorties=(None if data.get("mission") is None
                     else sortie_plan_from_dict(data["mission"])),
        )
    except TrajectoryFormatError as error:
        raise PlanFormatError(str(error)) from error
    except (KeyError, TypeError, ValueError) as error:
        raise PlanFormatError(f"malformed plan file ({type(error).__name__}: {error})") from error


def save_plan(plan: Plan, path: str | Path) -> None:
    """Write plan.json atomically."""
    write_text_atomic(path, json.dumps(plan_to_dict(plan), indent=1) + "\n")


def load_plan(path: str | Path) -> Plan:
    """Read plan.json; raises :class:`PlanFormatError` on a corrupt or foreign file."""
    file = Path(path)
    text = read_text(file, PlanFormatError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise PlanFormatError(f"{file}: not valid JSON ({error})") from error
    except RecursionError:  # nesting deeper than the interpreter's stack
        raise PlanFormatError(f"{file}: not a plan: nested too deeply") from None
    try:
        return plan_from_dict(data)
    except PlanFormatError as error:
        raise PlanFormatError(f"{file}: {error}") from error


def zone_summary(zones: dict) -> str:
    """One line of ``stats["zones"]``: smallest clearance, links around zones, loop times."""
    text = (f"zones: clearance {zones['clearance_min_m']:.3g} m (clearance_m "
            f"{zones['clearance_m']:g}, nearest {zones['nearest_zone']}), "
            f"{zones['detour_links']} links around them")
    if "loop_time_without_zones_s" in zones:
        text += (f", loop {zones['loop_time_s']:g} s ({zones['loop_time_without_zones_s']:g} s "
                 f"without zones)")
    return text
