"""The same sweep on a real Dask cluster (a LocalCluster of worker processes on loopback)
gives the table the embedded default gives."""

from __future__ import annotations

from pathlib import Path

import pytest

from famsim.cli import main
from famsim.sweep import load_sweep, read_table, run_sweep

distributed = pytest.importorskip("distributed")

HERE = Path(__file__).parent


def test_a_local_cluster_gives_the_local_table(tmp_path):  # noqa: ANN001
    spec = load_sweep(HERE / "small_sweep.toml")
    local = run_sweep(spec, tmp_path / "local", progress=False, figures=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        remote = run_sweep(
            spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, figures=False
        )
    assert remote.ran == spec.run_count
    assert read_table(tmp_path / "dask" / "runs.parquet") == read_table(tmp_path / "local" / "runs.parquet")
    assert local.rows == remote.rows


def test_an_unreachable_scheduler_is_named(tmp_path, capsys):  # noqa: ANN001
    code = main(
        [
            "sweep",
            str(HERE / "small_sweep.toml"),
            "--out",
            str(tmp_path / "b"),
            "--scheduler",
            "tcp://127.0.0.1:1",
        ]
    )
    assert code == 2
    error = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in error and "--scheduler" in error
    assert "Traceback" not in error


def test_a_cluster_without_workers_is_an_error_not_a_traceback(tmp_path):  # noqa: ANN001
    import subprocess
    import sys

    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None) as cluster:
        completed = subprocess.run(
            [
                sys.executable,
                "-m",
                "famsim.cli",
                "sweep",
                str(HERE / "small_sweep.toml"),
                "--out",
                str(tmp_path / "o"),
                "--scheduler",
                cluster.scheduler_address,
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert completed.returncode == 2
    assert "No valid workers found" in completed.stderr and "run the same command again" in completed.stderr
    assert "Traceback" not in completed.stderr
