"""Test runs get ROS domains of their own: the caller's if set, else a free one in 1..232."""

from __future__ import annotations

import subprocess
import sys

from ros_helpers import MAX_DOMAIN_ID, TESTS_DIR, PythonChild, child_env

CLAIM = (
    "import sys\n"
    "from ros_helpers import claim_domain_id\n"
    "print(claim_domain_id(start=int(sys.argv[1]), lock_dir=sys.argv[2]), flush=True)\n"
    "sys.stdin.readline()\n"  # hold the claim until told to go
)


def test_concurrent_runs_never_share_a_domain_even_when_they_start_alike(tmp_path):
    """Four processes that all start their search at 232 (pid % 232 collisions): four ids."""
    children = [subprocess.Popen([sys.executable, "-c", CLAIM, "232", str(tmp_path)],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                 env=child_env()) for _ in range(4)]
    try:
        ids = [int(child.stdout.readline()) for child in children]
    finally:
        for child in children:
            child.communicate("\n", timeout=30)
    assert sorted(ids) == [1, 2, 3, 232]  # 232 first, then round to 1, 2, 3: never above 232
    # the claims ended with the processes: a new one gets the first id again
    again = subprocess.run([sys.executable, "-c", CLAIM, "232", str(tmp_path)], input="\n",
                           capture_output=True, text=True, env=child_env(), timeout=30)
    assert again.stdout.strip() == "232"


def run_isolation(domain: str | None) -> subprocess.CompletedProcess:
    env = child_env()
    env.pop("ROS_DOMAIN_ID", None)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = domain
    code = "from ros_helpers import isolate_ros_environment; print(isolate_ros_environment())"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=30)


def test_a_domain_the_caller_set_is_kept_and_checked():
    assert run_isolation("77").stdout.strip() == "77"
    assert run_isolation("0").stdout.strip() == "0"
    free = int(run_isolation(None).stdout)
    assert 1 <= free <= MAX_DOMAIN_ID
    refused = run_isolation("233")
    assert refused.returncode != 0 and "expected a whole number 0..232" in refused.stderr


def test_pytest_runs_keep_the_callers_domain(tmp_path):
    """The real conftest, in a pytest run of its own started with ROS_DOMAIN_ID=151."""
    import shutil

    shutil.copy(TESTS_DIR / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_probe.py").write_text(
        "import os\n\ndef test_probe():\n    print('DOMAIN', os.environ['ROS_DOMAIN_ID'])\n")
    env = child_env(extra={"ROS_DOMAIN_ID": "151"})
    with PythonChild(["-m", "pytest", "-p", "no:cacheprovider", "-q", "-s", str(tmp_path)],
                     env=env, cwd=tmp_path) as child:
        assert child.wait_for_line(lambda line: "DOMAIN" in line, 60).endswith("DOMAIN 151")
        assert child.wait(60) == 0, child.describe()
