"""Mutation testing of the modules a flight's safety rests on (issue 22): ``make mutation``.

mutmut 3 (requirements-mutation.txt) mutates the targets below: every function of a module,
or the named functions of the modules where only part of the code decides what is safe
(region.py's constraints, the nodes' parameter validation). The chosen fast tests
(:data:`TESTS`) run against each mutant; a mutant no test fails on is a survivor. Survivors
that cannot be killed are listed, each with its reason, in ``benchmarks/mutation_survivors.yaml``;
the run prints every survivor with file, line and mutation, marked ``listed`` (with the
reason) or ``NEW``, and a summary per module.

How the mutated code reaches the tests: the suite imports the installed package (never the
work tree), so this script copies ftop_core, ftop_ros and tests/ into a scratch directory
(``.venv/.mutation``) and runs mutmut there. mutmut writes the mutated copy (every mutant at
once, behind a switch per function) to ``mutants/`` and puts it first on ``sys.path``, ahead
of the installed package in site-packages; the ament share directory and the ftop_msgs
messages still come from the venv. Before the mutants it runs the tests with every
function's switch set to "fail" and stops if they pass: the tests really import the mutated
copy. Each mutant then runs in a fork of a process that collected the tests, with only the
chosen tests that call the mutated function (from a first, recorded run), pytest ``-x``.

Then the probes: the issue's deliberate bugs (check_limits accepting 5 % above the limit, the
ENU/NED yaw sign, the Kalman posterior with 2 % more noise, ...) written into a copy of the
sources that is put first on PYTHONPATH (the installed package behind it); each must make a
chosen test fail. The copy's ``ftop_core.__file__`` is checked first.

Usage (from the repository root, with the venv of ``make install``)::

    nice -n 19 .venv/bin/python benchmarks/mutation.py [--only limits,frames] [--jobs 2]
        [--no-probes] [--check]

``--check`` exits 1 when a module is below 90 % killed or has an unlisted survivor. Figures
of the last full run: docs/mutation.md.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
SURVIVORS_FILE = ROOT / "benchmarks" / "mutation_survivors.yaml"
TARGET_KILL_RATE = 0.90


@dataclass(frozen=True)
class Target:
    """One module to mutate: its file, the functions to mutate (None: all), a short name."""

    name: str
    path: str
    functions: tuple[str, ...] | None = None
    # the groups where no survivor may be left (limit checks, frames, stale/link/pilot, Kalman)
    strict: bool = False


TARGETS = (
    Target("limits", "ftop_core/mavlink/limits.py", strict=True),
    # the one place the limits are computed and checked (planner and tracker alike, issue 16)
    Target("vehicle_limits", "ftop_core/planning/vehicle_limits.py", strict=True),
    Target("frames", "ftop_core/mavlink/frames.py", strict=True),
    Target("setpoint", "ftop_core/mavlink/setpoint.py"),
    Target("flight", "ftop_core/mavlink/flight.py"),
    Target("kalman", "ftop_core/estimation/kalman.py", strict=True),
    Target("uncertainty", "ftop_core/planning/uncertainty.py"),
    # the constraints of the region SOCP and the feasibility bounds, not the dwell search
    Target("region", "ftop_core/planning/region.py", functions=(
        "Limits.__post_init__", "Region.__post_init__", "_vec2", "knot_count",
        "boundary_control_points", "duration_lower_bound", "_stencil", "_bezier_stencil",
        "_Builder.*", "_build_template", "_max_violation", "_setup", "stopping",
        "_hardest_braking_distance", "dwell_impossible_reason", "needs_hover",
    )),
    Target("trajectory", "ftop_core/planning/trajectory.py"),
    Target("tracker_parameters", "ftop_ros/tracker_node.py",
           functions=("settings_from_parameters",)),
    Target("planner_parameters", "ftop_ros/planner_settings.py", functions=(
        "coerce_value", "settings_from_parameters", "VehicleLimitValues.*",
        "vehicle_limit_values", "resolve_limits",
    )),
)

#: The fast tests (pure computation, no node, no network; seconds each) that guard the targets.
#: mutmut runs, per mutant, only those of them that call the mutated function.
TESTS = (
    "tests/test_mavlink_limits.py",
    "tests/test_limit_boundaries.py",
    "tests/test_mavlink_frames.py",
    "tests/test_mavlink_setpoint.py",
    "tests/test_setpoint_fields.py",
    "tests/test_mavlink_flight.py",
    "tests/test_flight_boundaries.py",
    "tests/test_mavlink_schedule.py",
    "tests/test_kalman.py",
    "tests/test_uncertainty.py",
    "tests/test_region.py",
    "tests/test_trajectory.py",
    "tests/test_planner_settings.py",
    "tests/test_planner_limit_boundaries.py",
    "tests/test_tracker_settings.py",
)

# mutmut's exit codes (mutmut.stats.status_by_exit_code) by what they mean here
KILLED = {1, 3}
TIMEOUT = {36, -24, 24, 152, 255}
SURVIVED = {0}
NO_TESTS = {5, 33}
NOT_CHECKED = {None}


@dataclass(frozen=True)
class Probe:
    """A deliberate bug: ``old`` replaced once by ``new`` in ``path``; ``tests`` must fail."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


PROBES = (
    Probe("check_limits accepts 5 % above the limit (issue 22)",
          "ftop_core/planning/vehicle_limits.py",
          "cap.limit * (1.0 + TOLERANCE)", "cap.limit * (1.05 + TOLERANCE)",
          ("tests/test_mavlink_limits.py", "tests/test_limit_boundaries.py")),
    Probe("ENU -> NED yaw with the wrong sign", "ftop_core/mavlink/frames.py",
          "return wrap_angle(math.pi / 2.0 - float(yaw_enu))",
          "return wrap_angle(float(yaw_enu) - math.pi / 2.0)", ("tests/test_mavlink_frames.py",)),
    Probe("Kalman posterior with 2 % more measurement noise", "ftop_core/estimation/kalman.py",
          "prior * v / (prior + v)", "prior * (1.02 * v) / (prior + 1.02 * v)",
          ("tests/test_kalman.py",)),
    Probe("region SOCP acceleration scaled by 1.03", "ftop_core/planning/region.py",
          "beta = dt * limits.a_max / limits.v_max",
          "beta = 1.03 * dt * limits.a_max / limits.v_max",
          ("tests/test_region.py",)),
)


@dataclass
class Mutant:
    """One mutant that no test killed: where it is, what it changes, why it may be left."""

    key: str
    target: Target
    status: str
    line: int = 0
    function: str = ""
    before: str = ""
    after: str = ""
    reason: str | None = None


@dataclass
class Tally:
    """Counts of one module's mutants by outcome, and its survivors."""

    mutants: int = 0
    killed: int = 0
    timeout: int = 0
    survived: int = 0
    no_tests: int = 0
    not_checked: int = 0
    listed: int = 0
    survivors: list[Mutant] = field(default_factory=list)

    @property
    def detected(self) -> int:
        """Killed or timed out."""
        return self.killed + self.timeout

    @property
    def checked(self) -> int:
        """Mutants with a verdict (a run stopped early leaves the others unchecked)."""
        return self.mutants - self.not_checked

    @property
    def rate(self) -> float:
        """Share of the checked mutants detected."""
        return self.detected / self.checked if self.checked else 1.0

    @property
    def rate_unlisted(self) -> float:
        """Share detected of the checked mutants not listed as equivalent / harmless."""
        rest = self.checked - self.listed
        return self.detected / rest if rest else 1.0


def module_of(path: str) -> str:
    return path[:-3].replace("/", ".")


def mangled(function: str) -> str:
    """The mutmut name of a function (``x_name``) or method (``xǁClassǁname``), globs kept."""
    if "." in function:
        cls, name = function.split(".", 1)
        return f"x\u01c1{cls}\u01c1{name}"
    return f"x_{function}"


def mutant_globs(target: Target) -> list[str]:
    module = module_of(target.path)
    if target.functions is None:
        return [f"{module}.*"]
    return [f"{module}.{mangled(f)}__mutmut_*" for f in target.functions]


def write_config(scratch: Path, targets: tuple[Target, ...], tests: tuple[str, ...]) -> None:
    lines = [
        "[tool.mutmut]",
        'source_paths = ["ftop_core", "ftop_ros"]',
        "only_mutate = [" + ", ".join(json.dumps(t.path) for t in targets) + "]",
        "pytest_add_cli_args_test_selection = [" + ", ".join(json.dumps(t) for t in tests) + "]",
        # the same examples for every mutant, no shrinking (tests/conftest.py); no cache files
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "--hypothesis-profile=mutation"]',
        "mutate_only_covered_lines = false",
        # mutants fork from a server that only collected the tests: a process that ran them
        # would hand its caches to every mutant (region.py's SOCP templates: a mutant of
        # _build_template would never run)
        'process_isolation = "forkserver"',
        'forkserver_warmup = "collect"',
        # a mutant that makes the tests 4x slower (CPU time) is a timeout, counted as detected:
        # mutmut's default (15x) spends most of a run on mutants that loop until a cap
        "timeout_multiplier = 4.0",
        "timeout_constant = 2.0",
        "use_git_change_detection = false",
        "",
    ]
    (scratch / "pyproject.toml").write_text("\n".join(lines))


def prepare_scratch(scratch: Path) -> None:
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for part in ("ftop_core", "ftop_ros", "tests"):
        shutil.copytree(ROOT / part, scratch / part, ignore=ignore)


def run_mutmut(scratch: Path, targets: tuple[Target, ...], jobs: int) -> int:
    mutmut = Path(sys.executable).parent / "mutmut"
    if not mutmut.exists():
        sys.exit(f"mutation: {mutmut} is missing (make mutation installs "
                 "requirements-mutation.txt)")
    globs = [g for t in targets for g in mutant_globs(t)]
    env = dict(os.environ, PYTHONSAFEPATH="1", PYTHONUNBUFFERED="1")
    command = [str(mutmut), "run", "--max-children", str(jobs), *globs]
    # mutmut's spinner and progress redraw one line with \r: keep the log, show a progress
    # line a minute and the lines that stay
    with open(scratch / "mutmut.log", "wb") as log, subprocess.Popen(
            command, cwd=scratch, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT) as process:
        assert process.stdout is not None
        shown, pending = time.monotonic(), b""
        latest, listing = "", False
        while chunk := process.stdout.read1(65536):
            log.write(chunk)
            pending += chunk
            *parts, pending = re.split(rb"[\r\n]", pending)
            for part in parts:
                text = part.decode(errors="replace").strip()
                if not text:
                    continue
                if text[0] in _SPINNER:
                    latest = text[1:].strip()
                elif text.startswith("Mutant results"):
                    listing = True  # one line per mutant follows: the report below says it
                elif not listing:
                    print(f"  mutmut: {text}", flush=True)
            if time.monotonic() - shown > 60 and latest:
                print(f"  [{time.strftime('%H:%M:%S')}] {latest}", flush=True)
                shown = time.monotonic()
        if latest:
            print(f"  {latest}")
        return process.wait()


_SPINNER = "\u280b\u2819\u2839\u2838\u283c\u2834\u2826\u2827\u2807\u280f"


def function_lines(path: Path) -> dict[str, int]:
    """``name`` / ``Class.name`` -> first line (decorators included) of each function."""
    tree = ast.parse(path.read_text())
    lines: dict[str, int] = {}

    def first(node: ast.AST) -> int:
        return min([node.lineno, *(d.lineno for d in node.decorator_list)])

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines[node.name] = first(node)
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines[f"{node.name}.{item.name}"] = first(item)
    return lines


def function_of(key: str) -> str:
    name = key.rsplit(".", 1)[1].rsplit("__mutmut_", 1)[0]
    if name.startswith("x_"):
        return name[2:]
    _, cls, method = name.split("\u01c1")
    return f"{cls}.{method}"


def locate(diff: str, start: int) -> tuple[int, str, str]:
    """(file line, original line, mutated line) of a unified diff of one function."""
    before, after, line = [], [], 0
    for text in diff.splitlines():
        hunk = re.match(r"@@ -(\d+)", text)
        if hunk:
            offset = int(hunk.group(1))
            continue
        if text.startswith(("---", "+++")):
            continue
        if text.startswith("-"):
            if not before:
                line = start + offset - 1
            before.append(text[1:].strip())
        elif text.startswith("+"):
            after.append(text[1:].strip())
        elif not before:
            offset += 1
    return line, " ".join(before), " ".join(after)


def load_listed() -> list[dict]:
    if not SURVIVORS_FILE.exists():
        return []
    return yaml.safe_load(SURVIVORS_FILE.read_text()) or []


def reason_for(mutant: Mutant, listed: list[dict]) -> str | None:
    for entry in listed:
        if (entry["file"] == mutant.target.path and entry["function"] == mutant.function
                and entry.get("before", "*") in ("*", mutant.before)
                and entry.get("after", "*") in ("*", mutant.after)):
            return str(entry["reason"])
    return None


def collect(scratch: Path, targets: tuple[Target, ...]) -> dict[str, Tally]:
    """Results of the mutants of ``targets`` from mutmut's records in the scratch tree."""
    sys.path.insert(0, str(scratch / "mutants"))
    cwd = os.getcwd()
    os.chdir(scratch)
    try:
        from mutmut.mutation.diff_apply import get_diff_for_mutant

        listed = load_listed()
        tallies: dict[str, Tally] = {}
        for target in targets:
            meta_file = scratch / "mutants" / (target.path + ".meta")
            if not meta_file.exists():
                continue  # not a target of the run in this scratch directory
            tally = tallies[target.name] = Tally()
            meta = json.loads(meta_file.read_text())
            starts = function_lines(ROOT / target.path)
            globs = mutant_globs(target)
            for key, code in sorted(meta["exit_code_by_key"].items(),
                                    key=lambda item: _natural(item[0])):
                if not any(fnmatch.fnmatchcase(key, g) for g in globs):
                    continue
                tally.mutants += 1
                if code in KILLED:
                    tally.killed += 1
                    continue
                if code in TIMEOUT:
                    tally.timeout += 1
                    continue
                status = ("survived" if code in SURVIVED else "no tests" if code in NO_TESTS
                          else "not checked" if code in NOT_CHECKED else f"exit {code}")
                if code in SURVIVED:
                    tally.survived += 1
                elif code in NOT_CHECKED:
                    tally.not_checked += 1
                    continue
                else:
                    tally.no_tests += 1
                mutant = Mutant(key, target, status, function=function_of(key))
                diff = get_diff_for_mutant(key, path=target.path)
                mutant.line, mutant.before, mutant.after = locate(
                    diff, starts.get(mutant.function, 0))
                mutant.reason = reason_for(mutant, listed)
                if mutant.reason is not None:
                    tally.listed += 1
                tally.survivors.append(mutant)
        return tallies
    finally:
        os.chdir(cwd)


def reached_functions(scratch: Path, targets: tuple[Target, ...]) -> tuple[int, int]:
    """(functions with mutants that the tests called through the mutated copy, all of them).

    From mutmut's recorded run: each call of a mutated function goes through its switch in
    ``mutants/``, which records the calling test; the installed package has no switches.
    """
    stats = json.loads((scratch / "mutants" / "mutmut-stats.json").read_text())
    called = {name for name, tests in stats["tests_by_mangled_function_name"].items() if tests}
    functions: set[str] = set()
    for target in targets:
        meta_file = scratch / "mutants" / (target.path + ".meta")
        if not meta_file.exists():
            continue
        meta = json.loads(meta_file.read_text())
        globs = mutant_globs(target)
        functions |= {key.rsplit("__mutmut_", 1)[0] for key in meta["exit_code_by_key"]
                      if any(fnmatch.fnmatchcase(key, g) for g in globs)}
    return len(functions & called), len(functions)


def _natural(key: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", key))


def report(tallies: dict[str, Tally], targets: tuple[Target, ...], elapsed: float) -> bool:
    """Print survivors and the summary; True when the target is met."""
    ok = True
    print("\n== survivors (file:line function: original -> mutated)")
    for target in targets:
        for m in tallies[target.name].survivors:
            mark = f"listed: {m.reason}" if m.reason is not None else "NEW"
            print(f"{m.target.path}:{m.line}: {m.function}: [{m.status}] {m.before!r} -> "
                  f"{m.after!r}  ({mark})")
    print("\n== summary")
    print(f"{'module':<20} {'mutants':>7} {'checked':>7} {'killed':>7} {'timeout':>7} "
          f"{'survived':>8} {'no tests':>8} {'listed':>6} {'detected':>8} {'of rest':>7}")
    total = Tally()
    for target in targets:
        t = tallies[target.name]
        unlisted = len(t.survivors) - t.listed
        verdict = ""
        if t.rate < TARGET_KILL_RATE:
            verdict, ok = f"  below {TARGET_KILL_RATE:.0%}", False
        if target.strict and unlisted:
            verdict, ok = verdict + f"  {unlisted} unlisted survivor(s) (none allowed)", False
        if t.not_checked:
            verdict += f"  ({t.not_checked} not checked: the run stopped early)"
        print(f"{target.name:<20} {t.mutants:>7} {t.checked:>7} {t.killed:>7} {t.timeout:>7} "
              f"{t.survived:>8} {t.no_tests:>8} {t.listed:>6} {t.rate:>8.1%} "
              f"{t.rate_unlisted:>7.1%}{verdict}")
        for name in ("mutants", "not_checked", "killed", "timeout", "survived", "no_tests",
                     "listed"):
            setattr(total, name, getattr(total, name) + getattr(t, name))
    print(f"{'total':<20} {total.mutants:>7} {total.checked:>7} {total.killed:>7} "
          f"{total.timeout:>7} {total.survived:>8} {total.no_tests:>8} {total.listed:>6} "
          f"{total.rate:>8.1%} {total.rate_unlisted:>7.1%}")
    print(f"mutation run: {elapsed:.0f} s wall on {os.cpu_count()} cores; "
          f"detected = (killed + timeout) / checked; of rest = the same of the checked "
          f"mutants not listed; listed = survivors with a reason in "
          f"{SURVIVORS_FILE.relative_to(ROOT)}")
    return ok and total.rate >= TARGET_KILL_RATE and total.not_checked == 0


def run_probes(scratch: Path) -> bool:
    """Each deliberate bug, alone, against its tests; True when every one is caught."""
    print("\n== probes: deliberate bugs against the installed package's tests")
    probe_root = scratch / "probe"
    ok = True
    for probe in PROBES:
        if probe_root.exists():
            shutil.rmtree(probe_root)
        shutil.copytree(ROOT / "ftop_core", probe_root / "ftop_core",
                        ignore=shutil.ignore_patterns("__pycache__"))
        shutil.copytree(ROOT / "ftop_ros", probe_root / "ftop_ros",
                        ignore=shutil.ignore_patterns("__pycache__"))
        source = probe_root / probe.path
        text = source.read_text()
        if text.count(probe.old) != 1:
            print(f"  {probe.name}: the code changed ({probe.old!r} found "
                  f"{text.count(probe.old)} times): update the probe")
            ok = False
            continue
        source.write_text(text.replace(probe.old, probe.new))
        env = dict(os.environ, PYTHONSAFEPATH="1", PYTHONPATH=str(probe_root),
                   PYTHONDONTWRITEBYTECODE="1")
        where = subprocess.run(
            [sys.executable, "-c", "import ftop_core; print(ftop_core.__file__)"],
            env=env, capture_output=True, text=True, check=True).stdout.strip()
        if not where.startswith(str(probe_root)):
            sys.exit(f"mutation: the probe copy is not imported ({where})")
        result = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
             "--hypothesis-profile=mutation", *probe.tests],
            cwd=ROOT, env=env, capture_output=True, text=True)
        caught = result.returncode == 1
        ok &= caught
        print(f"  {'caught' if caught else 'NOT CAUGHT'} (pytest exit {result.returncode}): "
              f"{probe.name}")
    shutil.rmtree(probe_root, ignore_errors=True)
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="comma-separated target names: "
                        + ", ".join(t.name for t in TARGETS))
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2,
                        help="mutants tested at once (default: the number of cores)")
    parser.add_argument("--scratch", type=Path, default=ROOT / ".venv" / ".mutation")
    parser.add_argument("--no-probes", action="store_true", help="skip the deliberate bugs")
    parser.add_argument("--probes-only", action="store_true",
                        help="only the deliberate bugs (a minute), no mutation run")
    parser.add_argument("--report-only", action="store_true",
                        help="print the results of the last run in --scratch again")
    parser.add_argument("--functions", help="with --only: comma-separated function names "
                        "(Class.method) to mutate instead of the targets' lists")
    parser.add_argument("--combine", type=lambda text: [Path(p) for p in text.split(",")],
                        help="with --report-only: comma-separated scratch directories of runs "
                        "of parts of the targets (--only); per target, the run that checked "
                        "the most of its mutants")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a module is below 90 %% or has an unlisted survivor")
    args = parser.parse_args(argv)
    args.scratch = args.scratch.resolve()
    targets = TARGETS
    if args.only:
        names = args.only.split(",")
        unknown = set(names) - {t.name for t in TARGETS}
        if unknown:
            parser.error(f"unknown target(s): {', '.join(sorted(unknown))}")
        targets = tuple(t for t in TARGETS if t.name in names)
    if args.functions:
        if not args.only:
            parser.error("--functions needs --only")
        chosen = tuple(args.functions.split(","))
        targets = tuple(Target(t.name, t.path, chosen, t.strict) for t in targets)
    if args.probes_only:
        args.scratch.mkdir(parents=True, exist_ok=True)
        return 0 if run_probes(args.scratch) or not args.check else 1
    start = time.monotonic()
    if not args.report_only:
        prepare_scratch(args.scratch)
        write_config(args.scratch, targets, TESTS)
        code = run_mutmut(args.scratch, targets, args.jobs)
        if code != 0:
            print(f"mutation: mutmut exited {code}", file=sys.stderr)
            return 2
    elapsed = time.monotonic() - start
    scratches = [p.resolve() for p in args.combine] if args.combine else [args.scratch]
    tallies: dict[str, Tally] = {}
    reached = functions = 0
    for scratch in scratches:
        for name, tally in collect(scratch, targets).items():
            if name not in tallies or tally.checked > tallies[name].checked:
                tallies[name] = tally
        got, out_of = reached_functions(scratch, targets)
        reached, functions = reached + got, functions + out_of
    missing = [t.name for t in targets if t.name not in tallies]
    if missing:
        sys.exit(f"mutation: no results for {', '.join(missing)} in {scratches}")
    ok = report(tallies, targets, elapsed)
    print(f"functions called by the tests through the mutated copy: {reached} of {functions} "
          "(mutmut's forced-fail run also failed the tests: they import the copy)")
    if not args.no_probes and not args.report_only:
        ok &= run_probes(args.scratch)
    return 1 if args.check and not ok else 0


if __name__ == "__main__":
    sys.exit(main())
