"""ftop_ros.launcher: real processes, real signals; nothing may outlive the launcher."""

from __future__ import annotations

import os
import signal
import sys
import textwrap

from ftop_ros.launcher import Launcher, ProcessSpec, ros_args, wait_until


def python(code: str) -> list[str]:
    return [sys.executable, "-u", "-c", textwrap.dedent(code)]


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie still answers kill(0): read its state
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_ros_args_keep_types_as_ros_reads_them():
    args = ros_args({"v_max": 10.0, "auto_start": True, "mavlink_url": "tcp:127.0.0.1:5760",
                     "system_id": 1}, namespace="uav1", remappings={"pose": "vehicle/pose"})
    assert args[:1] == ["--ros-args"]
    assert ["-r", "__ns:=uav1"] == args[1:3]
    assert "pose:=vehicle/pose" in args
    assert "v_max:=10.0" in args and "auto_start:=true" in args and "system_id:=1" in args
    listed = ros_args({"mavlink_urls": ["udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760"],
                       "home": [-35.0, 149.0, 584.0]})
    assert 'mavlink_urls:=["udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760"]' in listed
    assert "home:=[-35.0, 149.0, 584.0]" in listed


def test_output_is_prefixed_logged_and_waitable(tmp_path):
    seen = []
    log = tmp_path / "run.log"
    with Launcher(log_path=log, echo=seen.append) as launcher:
        child = launcher.start(ProcessSpec("talker", python("print('ready', flush=True)\n"
                                                            "import signal; signal.pause()")))
        assert child.wait_for_output(lambda line: line == "ready", timeout=20)
    assert "[talker] ready" in seen
    assert "[talker] ready" in log.read_text()
    assert not child.alive()


def test_sigint_first_then_escalation_and_reverse_order(tmp_path):
    order = tmp_path / "order.txt"
    polite = python(f"""
        import signal, sys, time
        def bye(*_):
            open({str(order)!r}, "a").write("first\\n"); sys.exit(0)
        signal.signal(signal.SIGINT, bye)
        print("up", flush=True)
        while True: time.sleep(0.1)
    """)
    stubborn = python(f"""
        import signal, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        open({str(order)!r}, "a").write("stubborn started\\n")
        print("up", flush=True)
        while True: time.sleep(0.1)
    """)
    with Launcher() as launcher:
        a = launcher.start(ProcessSpec("polite", polite, stop_timeout=5.0))
        b = launcher.start(ProcessSpec("stubborn", stubborn, stop_timeout=0.5))
        assert a.wait_for_output(lambda s: s == "up", 20)
        assert b.wait_for_output(lambda s: s == "up", 20)
        codes = launcher.stop_all()
    assert codes["polite"] == 0
    assert codes["stubborn"] == -signal.SIGKILL
    # stubborn (started last) is stopped first, then polite
    assert list(codes) == ["stubborn", "polite"]
    assert order.read_text().splitlines() == ["stubborn started", "first"]


def test_grandchildren_do_not_outlive_the_launcher(tmp_path):
    spawner = python("""
        import signal, subprocess, sys
        # both live until they are stopped
        child = subprocess.Popen([sys.executable, "-c", "import signal; signal.pause()"])
        print(child.pid, flush=True)
        signal.pause()
    """)
    with Launcher() as launcher:
        parent = launcher.start(ProcessSpec("spawner", spawner, stop_timeout=2.0))
        assert parent.wait_for_output(lambda s: s.strip().isdigit(), 20)
        grandchild = int(next(line for line in parent.lines if line.strip().isdigit()))
        assert pid_alive(grandchild)
    assert wait_until(lambda: not pid_alive(grandchild), timeout=5.0)


def test_a_process_that_ends_is_reported_failed():
    with Launcher() as launcher:
        launcher.start(ProcessSpec("short", python("raise SystemExit(3)")))
        assert wait_until(lambda: bool(launcher.failed()), timeout=20)
        assert launcher.failed()[0].process.returncode == 3
