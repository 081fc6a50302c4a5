"""`skein_swarm.tune` gives `skein tune`'s table, row for row and bit for bit."""

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

import skein_swarm as sk

# paper-fig4 shortened to 12 s, settling to 0.1, with a [tune] section (as the CLI's own tune test).
EXTRA = "\n[analysis]\nsettle_tolerance = 0.1\n\n[tune]\naa_weight = 0.0\ndistance_margin = 0.1\n"


@pytest.fixture
def fig4(tmp_path):
    text = sk.Scenario.preset("paper-fig4").to_toml()
    short = text.replace("t_end = 50.0", "t_end = 12.0", 1).replace("output_dt = 0.01", "output_dt = 0.05", 1)
    assert short.count("12.0") > text.count("12.0"), "the preset's t_end line changed"
    text = short
    path = tmp_path / "fig4.toml"
    path.write_text(text + EXTRA)
    return path


def test_tune_equals_the_cli_table(fig4, skein, tmp_path):
    out = tmp_path / "tune"
    skein(
        "tune", fig4, "--param", "gains.a=2..40", "--log", "gains.a", "--param", "gains.b=2..40",
        "--seeds", "0..2", "--test-seeds", "5..6", "--population", "4", "--budget", "8", "--out", out,
    )  # fmt: skip
    cli = pd.read_csv(out / "tune.csv", keep_default_na=False, na_values=["NaN"])
    ours = sk.tune(
        sk.Scenario.from_toml(str(fig4)),
        {"gains.a": (2, 40), "gains.b": (2, 40)},
        log=["gains.a"],
        seeds=range(2),
        budget=8,
        population=4,
    )
    assert list(ours.table.columns) == list(cli.columns)
    assert len(ours.table) == len(cli) == 8
    for name in cli.columns:
        a, b = ours.table[name], cli[name]
        if name == "reason":
            assert a.tolist() == b.astype(str).tolist()
        elif name == "feasible":
            assert a.tolist() == b.tolist()
        else:
            x, y = a.to_numpy(dtype=np.float64), b.to_numpy(dtype=np.float64)
            assert all((math.isnan(p) and math.isnan(q)) or p == q for p, q in zip(x, y)), name
    # The best row is the table's smallest objective (the earliest on a tie), feasible here.
    k = int(np.argmin(cli["objective"].to_numpy()))
    assert ours.best == {"gains.a": cli["gains.a"][k], "gains.b": cli["gains.b"][k]}
    assert bool(ours.best_row["feasible"])
    tuned = tomllib.loads(ours.scenario.to_toml())["gains"]
    assert (tuned["a"], tuned["b"]) == (ours.best["gains.a"], ours.best["gains.b"])


def test_bad_input_raises_before_any_run(fig4):
    s = sk.Scenario.from_toml(str(fig4))
    with pytest.raises(ValueError, match="budget"):
        sk.tune(s, {"gains.a": (2, 40)}, budget=0)
    with pytest.raises(ValueError, match="LOW < HIGH"):
        sk.tune(s, {"gains.a": (40, 2)})
    with pytest.raises(ValueError, match="gains.nope"):
        sk.tune(s, {"gains.nope": (1, 2)})
    with pytest.raises(ValueError, match="LOW > 0"):
        sk.tune(s, {"gains.a": (0, 2)}, log=["gains.a"])
