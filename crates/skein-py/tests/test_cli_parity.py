"""The same seed gives what `skein run` writes, bit for bit."""

import csv
import json
import math

import numpy as np
import pytest

import skein_swarm as sk

PRESETS = ["paper-fig4", "hierarchy-12", "paper-fig4-radio"]


def read_csv(path):
    """Header and rows of a CSV file, each field parsed by Python's float (exact) or kept as text."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def same_float(a, b):
    """Equal as IEEE doubles (NaN equals NaN)."""
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def assert_table_equals_csv(df, path):
    header, rows = read_csv(path)
    assert list(df.columns) == header
    assert len(df) == len(rows)
    for k, name in enumerate(header):
        column = df[name]
        cli = [r[k] for r in rows]
        if name == "role":
            assert list(column.astype(str)) == cli
        elif column.dtype.kind == "i":
            assert column.tolist() == [int(x) for x in cli], name
        else:
            ours = column.to_numpy(dtype=np.float64)
            theirs = np.array([float(x) for x in cli])
            assert ours.view(np.int64).tolist() == theirs.view(np.int64).tolist() or all(
                same_float(a, b) for a, b in zip(ours, theirs)
            ), f"{path.name}: column {name} differs"


def assert_summary_equal(ours, cli):
    assert list(ours) == list(cli), "the same keys in the same order"
    for k in ours:
        if k == "wall_time_s":
            continue
        assert ours[k] == cli[k], k


@pytest.mark.parametrize("preset", PRESETS)
def test_trajectory_metrics_summary_equal_cli(preset, skein, tmp_path):
    seed = 3
    out = tmp_path / "run"
    skein("run", "--preset", preset, "--seed", seed, "--out", out, "--quiet")
    run = sk.Simulation(sk.Scenario.preset(preset), seed=seed).run()
    assert len(run.trajectory) > 1000
    assert_table_equals_csv(run.trajectory, out / "trajectory.csv")
    assert_table_equals_csv(run.metrics, out / "metrics.csv")
    assert_summary_equal(run.summary, json.loads((out / "summary.json").read_text()))

    loaded = sk.load_run(out)
    for name in run.trajectory.columns:
        assert loaded.trajectory[name].equals(run.trajectory[name]), name
    assert loaded.metrics.equals(run.metrics)


def test_load_run_reads_parquet_folders(skein, tmp_path):
    pytest.importorskip("pyarrow")
    scenario = sk.Scenario.preset("hierarchy-12").with_(**{"output.format": "parquet"})
    path = tmp_path / "s.toml"
    path.write_text(scenario.to_toml())
    out = tmp_path / "run"
    skein("run", path, "--out", out, "--quiet")
    assert (out / "trajectory.parquet").exists() and not (out / "trajectory.csv").exists()
    loaded = sk.load_run(out)
    run = sk.Simulation(sk.Scenario.from_toml(path)).run()
    assert loaded.trajectory.equals(run.trajectory)
    assert loaded.metrics.equals(run.metrics)
    assert loaded.summary["scenario_sha256"] == run.summary["scenario_sha256"]


def test_load_run_names_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="summary.json"):
        sk.load_run(tmp_path)


@pytest.mark.parametrize("preset", ["failover", "paper-fig7", "hierarchy-3d", "corridor"])
def test_other_presets_equal_cli(preset, skein, tmp_path):
    """Failures and take-overs, obstacles, 3-D, shapes: the same tables and summary."""
    out = tmp_path / "run"
    skein("run", "--preset", preset, "--out", out, "--quiet")
    run = sk.Simulation(sk.Scenario.preset(preset)).run()
    assert_table_equals_csv(run.trajectory, out / "trajectory.csv")
    assert_table_equals_csv(run.metrics, out / "metrics.csv")
    assert_summary_equal(run.summary, json.loads((out / "summary.json").read_text()))


def test_a_quadrotor_run_equals_cli(skein, tmp_path):
    """Quadrotors (docs/vehicles.md) fly the same in Python as in `skein run`: trajectory, metrics with
    the vehicle columns, and the summary with its vehicles figures."""
    scenario = sk.Scenario.preset("paper-fig4").with_(**{"vehicle.model": "quadrotor", "vehicle.preset": "x500", "sim.t_end": 5.0})
    path = tmp_path / "q.toml"
    path.write_text(scenario.to_toml())
    out = tmp_path / "run"
    skein("run", path, "--out", out, "--quiet", check=False)
    run = sk.Simulation(sk.Scenario.from_toml(path)).run()
    assert {"max_tilt_deg", "max_tracking_error", "saturated_vehicles"} <= set(run.metrics.columns)
    assert_table_equals_csv(run.trajectory, out / "trajectory.csv")
    assert_table_equals_csv(run.metrics, out / "metrics.csv")
    cli = json.loads((out / "summary.json").read_text())
    assert_summary_equal(run.summary, cli)
    assert run.summary["integrator"] == "fleet-rk4"
    assert run.summary["vehicles"]["quadrotors"] == 4
    assert 0 < run.summary["vehicles"]["max_tilt_deg"] < 180
    assert (out / "vehicles.csv").exists()
