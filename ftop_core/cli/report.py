"""``ftop report PATH``: the mission report of a flight record (registered into ``ftop``).

    ftop report RECORD [--namespace NS] [--min-loops N] [-o report.json] [--plot mission.png]

RECORD is a rosbag2 directory (MCAP or SQLite storage), written by ftop's recorder_node (the
demo's ``demo-output/bag``) or by ``ros2 bag record`` of the mission's topics. The report is
:func:`ftop_core.records.mission.report_from_record` (the demo's own report is this function on
its own record): loops and coverage, replan switches, worst variance flown against the bound,
tracking error, NEES, and the verdict, printed as the demo prints it; ``-o`` writes the JSON
of ``demo-output/report.json`` (without the demo's process exit codes), ``--plot`` the PNG.
Exit 0 whether or not the mission met its plan (the verdict line and ``met_plan`` say so);
2 for a record that cannot be read or lacks what the report needs (the message names it).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..fileio import OutputFiles, write_text_atomic
from .interrupt import outputs_committed

__all__ = ["register"]


def _command_error_type() -> type[Exception]:
    from .commands import CommandError  # lazy: cli imports this module

    return CommandError


def _min_loops(text: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from error
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _cmd_report(args: argparse.Namespace) -> int:
    from ..evaluation.mission import MissionCriteria, format_report, report_json
    from ..records.bag import RecordError
    from ..records.mission import report_from_record

    error_type = _command_error_type()
    with OutputFiles(error_type, on_commit=outputs_committed) as outputs:
        json_path = outputs.reserve(args.output, "-o") if args.output else None
        plot_path = outputs.reserve(args.plot, "--plot") if args.plot else None
        try:
            criteria = (MissionCriteria() if args.min_loops is None
                        else MissionCriteria(min_loops=args.min_loops))
            record, report = report_from_record(args.record, criteria, args.namespace)
        except RecordError as error:
            raise error_type(str(error)) from None
        if json_path is not None:
            summary: dict[str, Any] = report_json(report, record)
            summary["record"] = str(args.record)
            write_text_atomic(json_path, json.dumps(summary, indent=1) + "\n")
        if plot_path is not None:
            from ..evaluation.mission_plot import plot_mission

            plot_mission(record, report, plot_path)
        outputs.commit()
    print(format_report(report, record))
    return 0


def register(subparsers: Any) -> None:
    """Add ``report`` to the ``ftop`` subcommands (imports nothing heavy: scipy is lazy)."""
    report = subparsers.add_parser(
        "report", help="the mission report of a flight record (rosbag2 directory)")
    report.add_argument("record", help="rosbag2 directory (metadata.yaml + .mcap), e.g. "
                                       "demo-output/bag")
    report.add_argument("--namespace", help="the vehicle namespace of the mission topics "
                                            "(default: the one namespace with a trajectory)")
    report.add_argument("--min-loops", type=_min_loops, default=None,
                        help="complete loops the mission needed to meet its plan "
                             "(default: 2, as make demo)")
    report.add_argument("-o", "--output", help="write the report as JSON here")
    report.add_argument("--plot", help="write the mission picture (PNG) here")
    report.set_defaults(func=_cmd_report)
