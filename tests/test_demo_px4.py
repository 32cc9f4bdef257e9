"""ftop_demo --autopilot px4: how the PX4 SITL is found and prepared (no flight here).

The flight itself is `make demo AUTOPILOT=px4` (README); these check the discovery order, the
refusal without a PX4 build, and the scratch bin/ of command links that PX4's start-up script
needs when a copy carries them as 3-byte files.
"""

from __future__ import annotations

import os
from pathlib import Path

from ftop_ros import demo


def fake_px4(root: Path, *, with_etc: bool = True) -> Path:
    binary = root / "bin" / "px4"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\n")
    binary.chmod(0o755)
    (root / "bin" / "px4-commander").write_bytes(b"px4\n")  # a lost symlink
    (root / "bin" / "px4-alias.sh").write_text("#!/bin/sh\n")  # a real file
    if with_etc:
        (root / "etc").mkdir()
    return binary


def test_found_by_argument_then_environment(tmp_path, monkeypatch):
    first = fake_px4(tmp_path / "a")
    second = fake_px4(tmp_path / "b")
    monkeypatch.setenv("FTOP_PX4", str(second))
    assert demo.find_px4(str(first)) == first.resolve()
    assert demo.find_px4(None) == second.resolve()


def test_a_binary_without_its_etc_tree_is_not_a_px4_sitl(tmp_path, monkeypatch):
    lone = fake_px4(tmp_path / "lone", with_etc=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FTOP_PX4", str(lone))
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    shared = Path(demo.__file__).resolve().parents[1].parent / "shared" / "px4" / "bin" / "px4"
    found = demo.find_px4(None)
    assert found is None or found == shared.resolve()  # only the installed tree's ../shared


def test_demo_refuses_without_px4(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FTOP_PX4", str(tmp_path / "missing"))
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    monkeypatch.setattr(demo, "find_px4", lambda explicit: None)
    assert demo.main(["--autopilot", "px4"]) == demo.EXIT_BAD_INPUT
    assert "no PX4 SITL found" in capsys.readouterr().err


def test_scratch_bin_links_every_command_to_the_binary(tmp_path):
    binary = fake_px4(tmp_path / "px4")
    target = tmp_path / "scratch" / "bin"
    demo._px4_bin(binary, target)
    assert os.readlink(target / "px4") == str(binary)
    assert os.readlink(target / "px4-commander") == str(binary)  # the stub, repaired
    assert os.readlink(target / "px4-alias.sh") == str(binary.parent / "px4-alias.sh")
    demo._px4_bin(binary, target)  # a second run replaces the first
    assert sorted(p.name for p in target.iterdir()) == ["px4", "px4-alias.sh", "px4-commander"]


def test_the_vehicle_and_tracker_use_the_instance(tmp_path):
    binary = fake_px4(tmp_path / "px4")
    args = demo.build_parser().parse_args(["--autopilot", "px4", "--px4", str(binary)])
    args.px4_instance = 3
    spec = demo._vehicle_spec(args, tmp_path / "params.yaml", tmp_path / "out")
    assert spec.command[1:5] == ["-d", "-i", "3", "-w"]
    assert spec.command[-1] == str(binary.parent.parent / "etc")
    assert spec.env["PX4_SYS_AUTOSTART"] == "10040"
    assert spec.env["PATH"].startswith(str(tmp_path / "out" / "px4" / "bin"))
    tracker = demo._node_specs(args, tmp_path / "problem.yaml", tmp_path / "params.yaml")[0]
    assert "mavlink_url:=udpin:127.0.0.1:14543" in tracker.command
