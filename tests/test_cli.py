"""The ``ftop`` command line, run as a real process (console script installed by pip)."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ftop_core.planning.uncertainty import steady_state_peak

FTOP = shutil.which("ftop", path=os.path.dirname(sys.executable)) or shutil.which("ftop")


def ftop(*args, cwd=None):
    assert FTOP, "the ftop console script is installed next to the interpreter"
    return subprocess.run([FTOP, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


PROGRESS_LINE = re.compile(r"^ftop \w+: .*\s\d+ % \(\d+ s\)$")


def assert_one_error_line(result, command, *fragments):
    """The README's promise: exit status 2 and one line ``ftop <command>: error: ...``.

    Progress lines (``ftop plan: FILE: regions  40 % (3 s)``: a plan longer than 2 s shows its
    stage, e.g. on a loaded machine) are not error lines and are left out.
    """
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert result.stdout == ""
    lines = [line for line in result.stderr.splitlines() if not PROGRESS_LINE.match(line)]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"ftop {command}: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def test_scenario_is_deterministic_and_validates(tmp_path):
    first, second = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert ftop("scenario", "--pois", "30", "--seed", "5", "-o", str(first)).returncode == 0
    assert ftop("scenario", "--pois", "30", "--seed", "5", "-o", str(second)).returncode == 0
    assert first.read_bytes() == second.read_bytes()
    data = yaml.safe_load(first.read_text())
    assert len(data["pois"]) == 30 and set(data) == {"sampling", "vehicle", "pois"}
    result = ftop("validate", str(first))
    assert result.returncode == 0
    assert result.stdout.count("\n") == 1 and "30 POIs" in result.stdout


def test_validate_rejects_bad_input_without_traceback(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "sampling: {rate_hz: 1.0}\nvehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n"
        "pois:\n"
        "  - {id: a, position: [0, 0, 20], radius: 10, process_noise: 0.5, measurement_noise: 40}\n"
        "  - {id: b, position: [5, 0, 20], radius: 10, process_noise: 0.5, measurement_noise: 40}\n"
    )
    result = ftop("validate", str(path))
    assert_one_error_line(result, "validate", f"{path}:3: ", "'a' and 'b' overlap")
    missing = ftop("validate", str(tmp_path / "nope.yaml"))
    assert_one_error_line(missing, "validate", f"{tmp_path / 'nope.yaml'}: cannot read")


def test_bound_json_matches_the_library():
    result = ftop("bound", "--w", "0.5,0.2", "--v", "40", "--fs", "1", "--loop-time", "100",
                  "--observations", "1,3", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    expected = steady_state_peak([0.5, 0.2], 40.0, 1.0, 100, [1, 3])
    assert data["peak_variance"] == pytest.approx(list(expected), rel=1e-12)
    assert data["max"] == pytest.approx(max(expected), rel=1e-12)


def test_bound_text_and_non_integer_loop():
    text = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100",
                "--observations", "2")
    assert text.returncode == 0 and "max:" in text.stdout
    refused = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100.5",
                   "--observations", "2")
    assert_one_error_line(refused, "bound", "--round up")
    rounded = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100.5",
                   "--observations", "2", "--round", "up", "--json")
    assert json.loads(rounded.stdout)["loop_samples"] == 101


@pytest.mark.parametrize(
    "args, message",
    [
        (["--w", "0.5,0.0"], "--w"),
        (["--w", "0.5,0.2", "--observations", "1,2,3"], "expected 1 or 3"),
        (["--w", "0.5", "--observations", "200"], "do not fit"),
        (["--w", "abc"], "comma-separated numbers"),
    ],
)
def test_bound_bad_input(args, message):
    base = {"--w": "0.5", "--v": "40", "--fs": "1", "--loop-time": "100", "--observations": "1"}
    for flag, value in zip(args[::2], args[1::2], strict=True):
        base[flag] = value
    flat = [item for pair in base.items() for item in pair]
    result = ftop("bound", *flat)
    assert_one_error_line(result, "bound", message)


def test_example_problem_validates():
    example = Path(__file__).parent.parent / "config" / "scenarios" / "paper_80.yaml"
    assert ftop("validate", str(example)).returncode == 0


def test_plan_writes_json_samples_and_plot(tmp_path):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "8", "--seed", "2", "--size", "150", "-o",
                str(problem)).returncode == 0
    out, csv, png = tmp_path / "plan.json", tmp_path / "samples.csv", tmp_path / "plan.png"
    result = ftop("plan", str(problem), "-o", str(out), "--samples", str(csv), "--dt", "0.05",
                  "--plot", str(png))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    for key in ("loop_time", "max_variance", "order", "pois", "trajectory", "stats"):
        assert key in data
    assert len(data["order"]) == 8 and len(data["pois"]) == 8
    for poi in data["pois"]:
        assert set(poi) >= {"id", "observations", "peak_variance", "dwell"}
        assert poi["observations"] >= 1 and len(poi["dwell"]) == 2
    assert data["max_variance"] == pytest.approx(max(p["peak_variance"] for p in data["pois"]))
    lines = csv.read_text().splitlines()
    assert lines[0] == "t,x,y,z,vx,vy,vz,ax,ay,az"
    rows = [list(map(float, line.split(","))) for line in lines[1:]]
    assert rows[0][0] == 0.0 and rows[-1][0] == pytest.approx(data["loop_time"])
    assert len(rows) == round(data["loop_time"] / 0.05) + 1
    assert rows[0][1:4] == pytest.approx(rows[-1][1:4], abs=1e-6)  # periodic
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_reports_an_infeasible_region(tmp_path):
    problem = tmp_path / "problem.yaml"
    problem.write_text(
        # a 0.1 m disc at j_max 0.1: even 1 m/s needs 3 m to stop
        "sampling: {rate_hz: 1.0}\n"
        "vehicle: {v_max: 100.0, a_max: 100.0, j_max: 0.1, altitude: 20.0}\n"
        "pois:\n"
        "  - {id: a, position: [0, 0, 20], radius: 0.1, process_noise: 0.5, "
        "measurement_noise: 40}\n"
        "  - {id: b, position: [90, 0, 20], radius: 10, process_noise: 0.5, "
        "measurement_noise: 40}\n"
    )
    result = ftop("plan", str(problem), "-o", str(tmp_path / "plan.json"))
    line = assert_one_error_line(result, "plan", f"{problem}: ")
    assert "POI 'a'" in line or "POI 'b'" in line
    assert not (tmp_path / "plan.json").exists()


def small_problem(tmp_path, pois=4):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", str(pois), "--seed", "3", "--size", "120", "-o",
                str(problem)).returncode == 0
    return problem


def test_a_failing_output_leaves_every_output_as_it_was(tmp_path):
    problem = small_problem(tmp_path)
    out = tmp_path / "out.json"
    out.write_text("old plan")
    before = sorted(p.name for p in tmp_path.iterdir())
    for extra, flag in ((["--samples", "/nonexistent/x.csv"], "--samples /nonexistent/x.csv"),
                        (["--plot", str(tmp_path / "no" / "plan.png")], "--plot"),
                        (["--samples", str(tmp_path)], "is a directory"),
                        (["--plot", str(out)], "also given as -o")):
        result = ftop("plan", str(problem), "-o", str(out), *extra)
        assert_one_error_line(result, "plan", flag)
        assert out.read_text() == "old plan"
        assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temporary files left
    result = ftop("plan", str(problem), "-o", str(problem))
    assert_one_error_line(result, "plan", "is an input of this command")
    assert "pois:" in problem.read_text()


def test_validate_names_the_file_and_line_of_bad_content(tmp_path):
    path = tmp_path / "dup.yaml"
    text = small_problem(tmp_path).read_text()
    path.write_text(text.replace("radius: 10.0", "radius: -5.0, radius: 10.0", 1))
    line = 1 + next(k for k, row in enumerate(text.splitlines()) if "radius: 10.0" in row)
    assert_one_error_line(ftop("validate", str(path)), "validate",
                          f"{path}:{line}:", "duplicate key 'radius'")
    png = tmp_path / "plan.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    assert_one_error_line(ftop("validate", str(png)), "validate", f"{png}:1:1: not UTF-8")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert_one_error_line(ftop("validate", str(empty)), "validate", f"{empty}: empty")


def test_file_names_that_are_not_utf8_still_print(tmp_path):
    problem = small_problem(tmp_path)
    odd = os.path.join(os.fsencode(tmp_path), b"\xff-problem.yaml")
    os.rename(problem, odd)
    result = subprocess.run([FTOP, "validate", odd], capture_output=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert b"\\udcff-problem.yaml: ok: 4 POIs" in result.stdout


def wait_running(process, seconds):
    """Wait until ftop's own code runs, then ``seconds`` more; the process must not end.

    ftop's code runs once numpy (which it imports first) is mapped into the process.

    Before that, SIGINT belongs to the interpreter's start-up, which no program controls: the
    ROS wheels' bootstrap re-executes the interpreter, which drops a pending SIGINT, and
    CPython's own start-up answers one with a traceback.
    """
    import time

    def mapped():
        with open(f"/proc/{process.pid}/maps") as maps:
            return "numpy" in maps.read()

    deadline = time.monotonic() + 60
    while not mapped():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "ftop did not start within 60 s"
        time.sleep(0.005)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)


# 0: while ftop imports numpy and the planner; 2.5 s: while planning (with forked workers)
@pytest.mark.parametrize("delay", [0.0, 2.5])
def test_ctrl_c_exits_130_with_one_line_and_writes_nothing(tmp_path, delay):
    import signal

    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "400", "--size", "1000", "--seed", "1", "-o",
                str(problem)).returncode == 0
    out = tmp_path / "plan.json"
    # 400 POIs and several cruise speeds: planning takes several seconds (about 6 s here, and
    # forks region workers), so that the 2.5 s case interrupts it mid-plan
    process = subprocess.Popen(
        [FTOP, "plan", str(problem), "-o", str(out), "--plot", str(tmp_path / "plan.png"),
         "--cruise-fractions", "1,0.95,0.9,0.85,0.8,0.75,0.7"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # as from a terminal: a test run started in the background inherits SIGINT ignored,
        # and ftop (rightly) leaves an ignored SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    wait_running(process, delay)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    # one error line, after the stage progress a plan longer than a couple of seconds prints
    *progress, last = stderr.splitlines()
    assert stdout == "" and last in ("ftop plan: interrupted", "ftop: interrupted"), stderr
    assert all(re.fullmatch(r"ftop plan: .*: [a-z ]+ +\d+ % \(\d+ s\)", line)
               for line in progress), stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["problem.yaml"]


def _sigint_as_from_a_terminal() -> None:
    """SIGINT at its default in the child (a test run in the background inherits it ignored)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


_COMMIT_WITH_A_CTRL_C = """
import os, signal, sys
from pathlib import Path
from ftop_core.cli.interrupt import install, outputs_committed
from ftop_core.fileio import OutputFiles

install(["ftop test"])
marks_done = sys.argv[2] == "marks-done"

def during_the_renames():
    os.kill(os.getpid(), signal.SIGINT)  # SIGINT is blocked here: it stays pending
    if marks_done:
        outputs_committed()

try:
    with OutputFiles(on_commit=during_the_renames) as outputs:
        outputs.reserve(Path(sys.argv[1]), "-o").write_text("done")
        outputs.commit()
    os.kill(os.getpid(), signal.SIGINT)  # and one after
    print("completed")
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.parametrize("hook, expected", [("marks-done", "completed"),
                                            ("only-kills", "interrupted")])
def test_ctrl_c_during_or_after_the_commit_does_not_report_an_interruption(tmp_path, hook,
                                                                           expected):
    """Exit 130 promises nothing was written: once the outputs are in place Ctrl-C is ignored.

    The contrast case (the hook only sends the signal) shows the pending SIGINT does arrive
    when the renames are over: without the commit hook it would interrupt completed work.
    """
    output = tmp_path / "out.txt"
    child = subprocess.run([sys.executable, "-c", _COMMIT_WITH_A_CTRL_C, str(output), hook],
                           capture_output=True, text=True, timeout=60,
                           preexec_fn=_sigint_as_from_a_terminal)
    assert child.returncode == 0 and child.stdout.strip() == expected, child.stderr
    assert output.read_text() == "done"


def test_the_console_entry_point_leaves_ctrl_c_ignored_for_the_interpreters_teardown(tmp_path):
    """After the exit status is decided a Ctrl-C cannot kill the process by SIGINT."""
    output = tmp_path / "problem.yaml"
    code = ("import os, signal, sys\n"
            "from ftop_core.cli import console\n"
            "sys.argv = ['ftop', 'scenario', '--pois', '3', '--seed', '1', '-o', "
            f"{str(output)!r}]\n"
            "status = console()\n"
            "ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"
            "print(status, ignored)\n"
            "sys.exit(status)\n")
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=60, preexec_fn=_sigint_as_from_a_terminal)
    assert (child.returncode, child.stdout.split()) == (0, ["0", "True"]), child.stderr
    assert output.is_file()


def test_a_closed_pipe_ends_quietly():
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before anything is written (`ftop ... | head`)
    try:
        result = subprocess.run([FTOP, "scenario", "--pois", "3", "--seed", "1"],
                                stdout=write_end, stderr=subprocess.PIPE, timeout=120)
    finally:
        os.close(write_end)
    assert result.returncode == 141 and result.stderr == b""


def test_plan_imports_nothing_it_does_not_use(tmp_path):
    """`ftop plan` without --plot loads no plotting, MAVLink, ROS or vehicle-simulation code.

    Nor, for a problem of a few hundred POIs, scipy.spatial (0.2 s of imports).
    """
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "8", "--seed", "1", "-o", str(problem)).returncode == 0
    result = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "ftop_core.cli", "plan", str(problem),
         "-o", str(tmp_path / "plan.json")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    imported = {line.rsplit("|", 1)[-1].strip() for line in result.stderr.splitlines()
                if line.startswith("import time:")}
    assert "ftop_core.planning.plan" in imported  # the measurement itself works
    unused = sorted(name for name in imported if name.split(".")[0] in (
        "matplotlib", "pymavlink", "rclpy", "dask") or name.startswith((
            "ftop_core.mavlink", "ftop_core.simulation.sitl_vehicle",
            "ftop_core.simulation.quadrotor", "ftop_core.simulation.simulate",
            "ftop_core.simulation.autopilot", "ftop_core.evaluation.experiments",
            "scipy.spatial")))
    assert unused == [], unused


def without_timings(data):
    """plan.json without the stats that measure time (the rest is deterministic)."""
    return {key: value for key, value in data.items() if key != "stats"}


def test_plan_one_vehicle_fleet_is_todays_plan(tmp_path):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "8", "--seed", "2", "--size", "150", "-o",
                str(problem)).returncode == 0
    plain, one, fleet_of_one = (tmp_path / f"{name}.json" for name in ("plain", "one", "fleet"))
    assert ftop("plan", str(problem), "-o", str(plain)).returncode == 0
    assert ftop("plan", str(problem), "-o", str(one), "--vehicles", "1").returncode == 0
    text = problem.read_text()
    with_fleet = tmp_path / "with_fleet.yaml"
    with_fleet.write_text(text + "fleet:\n  vehicles:\n    - {id: solo, namespace: /solo}\n")
    result = ftop("plan", str(with_fleet), "-o", str(fleet_of_one))
    assert result.returncode == 0, result.stderr
    reference = json.loads(plain.read_text())
    assert "vehicles" not in reference and "fleet" not in reference
    for other in (one, fleet_of_one):
        data = json.loads(other.read_text())
        assert set(data) == set(reference)
        assert without_timings(data) == without_timings(reference)
        assert set(data["stats"]) == set(reference["stats"])


def test_plan_vehicles_writes_a_fleet_plan(tmp_path):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "16", "--seed", "4", "--size", "220", "-o",
                str(problem)).returncode == 0
    single, fleet = tmp_path / "single.json", tmp_path / "fleet.json"
    assert ftop("plan", str(problem), "-o", str(single)).returncode == 0
    result = ftop("plan", str(problem), "-o", str(fleet), "--vehicles", "2")
    assert result.returncode == 0, result.stderr
    assert "ftop fleet of 2" in result.stdout and "worst bound" in result.stdout
    data = json.loads(fleet.read_text())
    assert data["fleet"]["vehicle_count"] == 2
    assert data["fleet"]["strategy"] in ("partition", "shared")
    assert [v["id"] for v in data["vehicles"]] == ["uav1", "uav2"]
    assert [v["namespace"] for v in data["vehicles"]] == ["/uav1", "/uav2"]
    assert data["fleet"]["closest_guaranteed_m"] >= 10.0
    covered = set()
    for vehicle in data["vehicles"]:
        for key in ("pois", "trajectory", "loop_time", "max_variance", "phase_s"):
            assert key in vehicle
        covered |= {p["id"] for p in vehicle["pois"]}
        assert vehicle["max_variance"] <= data["max_variance"]
    assert covered == {p["id"] for p in data["pois"]}
    assert data["max_variance"] == pytest.approx(max(p["peak_variance"] for p in data["pois"]))
    assert data["max_variance"] < json.loads(single.read_text())["max_variance"]
    shared = tmp_path / "shared.json"
    result = ftop("plan", str(problem), "-o", str(shared), "--vehicles", "3",
                  "--fleet-strategy", "shared")
    assert result.returncode == 0, result.stderr
    data = json.loads(shared.read_text())
    assert data["fleet"]["strategy"] == "shared" and data["fleet"]["separation_check"] == "time"
    period = data["fleet"]["common_period_s"]
    assert [v["phase_s"] for v in data["vehicles"]] == pytest.approx([0, period / 3,
                                                                      2 * period / 3])


@pytest.mark.parametrize("args, fragment", [
    (["--vehicles", "0"], "argument --vehicles: 0 is outside 1 to 64 vehicles"),
    (["--vehicles", "two"], "argument --vehicles: expected a whole number, got 'two'"),
    (["--fleet-strategy", "shared"], "--fleet-strategy: only for a fleet"),
    (["--vehicles", "2", "--method", "linear"], "--method linear: a fleet is planned with ftop"),
    (["--vehicles", "2", "--plot", "x.png"], "--samples and --plot: not for a fleet yet"),
    (["--vehicles", "5"], "5 POIs cannot be split among 5 vehicles"),
])
def test_plan_vehicles_bad_input(tmp_path, args, fragment):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "5", "--seed", "3", "--size", "150", "-o",
                str(problem)).returncode == 0
    if args == ["--vehicles", "5"]:  # partition impossible, and the shared loop not separated
        problem.write_text(problem.read_text() + "fleet: {min_separation_m: 1000, vehicles: "
                           "[{id: a}, {id: b}, {id: c}, {id: d}, {id: e}]}\n")
    result = ftop("plan", str(problem), "-o", str(tmp_path / "plan.json"), *args)
    assert_one_error_line(result, "plan", fragment)
    assert not (tmp_path / "plan.json").exists()


def test_plan_vehicles_must_match_the_problems_fleet(tmp_path):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "6", "--seed", "3", "--size", "150", "-o",
                str(problem)).returncode == 0
    problem.write_text(problem.read_text() + "fleet: [{id: a}, {id: b}]\n")
    result = ftop("plan", str(problem), "-o", str(tmp_path / "plan.json"), "--vehicles", "3")
    assert_one_error_line(result, "plan", "--vehicles 3:", "has a fleet of 2 vehicles")
