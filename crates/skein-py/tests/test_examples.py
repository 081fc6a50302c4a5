"""The example scripts run and write what they say."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def test_paper_fig5_6_writes_both_figures(tmp_path):
    pytest.importorskip("matplotlib")
    p = subprocess.run(
        [sys.executable, str(REPO / "examples/python/paper_fig5_6.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, check=True,
    )
    for name in ("fig5_positions.png", "fig6_velocities.png"):
        png = (tmp_path / name).read_bytes()
        assert png.startswith(b"\x89PNG") and len(png) > 10_000
    error = float(p.stdout.split("final max velocity error ")[1].split(";")[0])
    assert error < 1e-2, "velocity consensus with the leader"


def test_benchmark_runs(skein_bin):
    p = subprocess.run(
        [sys.executable, str(REPO / "crates/skein-py/bench/overhead.py"), "--skein", skein_bin,
         "--preset", "paper-fig4", "--steps", "2000"],
        capture_output=True, text=True, check=True,
    )
    assert "Python-side overhead" in p.stdout and "same summary as the CLI: True" in p.stdout
