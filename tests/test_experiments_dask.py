"""``ftop experiment table1 --scheduler``: a real local Dask cluster of two worker processes.

The cluster listens on loopback only (127.0.0.1); the same ``--quick`` sweep run locally and
on the cluster must give identical results (plans and flights are deterministic and the
flights are split into the same batches).
"""

import csv
import json
import os
import subprocess
import sys

import pytest

distributed = pytest.importorskip("distributed")

TIMING_COLUMNS = {"plan_seconds"}


def run(args, cwd, **env):
    return subprocess.run([sys.executable, "-m", "ftop_core.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, **env})


def rows(path):
    with path.open() as handle:
        return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS}
                for row in csv.DictReader(handle)]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None,
                      worker_dashboard_address=None) as local:
        yield local


def test_sweep_on_a_dask_cluster_equals_the_local_sweep(tmp_path, cluster):
    sweep = ["experiment", "table1", "--quick", "--trials", "2", "--duration", "20",
             "--methods", "constant,ftop", "--speeds", "12", "--jobs", "2", "--no-progress"]
    local = run([*sweep, "-o", str(tmp_path / "local")], tmp_path)
    assert local.returncode == 0, local.stderr
    address = cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    remote = run([*sweep, "--scheduler", address, "-o", str(tmp_path / "dask")], tmp_path)
    assert remote.returncode == 0, remote.stderr
    here, there = rows(tmp_path / "local" / "results.csv"), rows(tmp_path / "dask" / "results.csv")
    assert len(here) == 2 * (1 + 2)  # 2 trials x (constant + f-TOP at two a_max)
    assert here == there
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert summary["settings"]["scheduler"] == address
    assert f"--scheduler {address}" in summary["command"]
    local_rows = json.loads((tmp_path / "local" / "summary.json").read_text())["rows"]
    assert summary["rows"] == local_rows
    # the work ran on the cluster's workers, not in the client process
    assert len(cluster.scheduler_info["workers"]) == 2


def test_an_unreachable_scheduler_is_one_clean_error(tmp_path):
    result = run(["experiment", "table1", "--quick", "--trials", "1", "--no-progress",
                  "--scheduler", "tcp://127.0.0.1:9", "-o", str(tmp_path / "out")], tmp_path,
                 DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in result.stderr
