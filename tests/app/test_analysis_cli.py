"""``dualguide analyze --csv``: tables, sentences, exclusions and the statistics CSV."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

import app.cli  # noqa: F401  (registers the commands)
from app.cli._app import cli

BUSHTUCKER = {
    "stick": [8, 9, 6, 5, 8, 7, 10, 12],
    "kangaroo": [7, 5, 2, 3, 4, 5, 2, 6],
    "fish": [1, 2, 3, 1, 5, 6, 7, 8],
    "grub": [6, 5, 8, 9, 8, 7, 2, 1],
}


def _write_csv(path: Path) -> Path:
    rows = []
    for i in range(8):
        for j, animal in enumerate(BUSHTUCKER):
            rows.append(
                {"who": f"p{i + 1}", "animal": animal, "pos": (i + j) % 4 + 1,
                 "retch": BUSHTUCKER[animal][i], "E": (i * j) % 5 + 1}
            )  # fmt: skip
    rows.append({"who": "p9", "animal": "stick", "pos": 1, "retch": 3, "E": 2})
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_analyze_csv_prints_tables_sentences_and_writes_statistics(tmp_path: Path) -> None:
    data = _write_csv(tmp_path / "long.csv")
    out = tmp_path / "stats.csv"
    args = ["analyze", "--csv", str(data), "--dv", "retch", "--dv", "E", "--within", "animal",
            "--subject", "who", "--order", "pos", "--lower-is-better", "retch",
            "--out", str(out)]  # fmt: skip
    result = CliRunner().invoke(cli, args, env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    text = result.output
    assert "excluded p9: no value for kangaroo; no value for fish; no value for grub" in text
    assert (
        "retch: There is no significant difference among four conditions "
        "(F(1.60, 11.19) = 3.79, p = .063, Greenhouse\u2013Geisser corrected)."
    ) in text
    assert "Overall experience (E): There is" in text
    assert "Order check: retch by trial position" in text
    assert "Every condition appears equally often at every trial position." in text

    stats = pd.read_csv(out)
    anova = stats[(stats.kind == "anova") & (stats.analysis == "condition")]
    assert list(anova.measure) == ["retch", "E"]
    retch = anova.iloc[0]
    assert (
        retch.F == pytest.approx(3.79, abs=0.005)
        and retch.p_gg == pytest.approx(0.063, abs=0.0005)
        and retch.n == 8
    )
    assert bool(retch.corrected)
    assert len(stats[(stats.kind == "posthoc") & (stats.analysis == "condition")]) == 12
    assert set(stats[stats.kind == "excluded"].subject) == {"p9"}
    order = stats[(stats.kind == "anova") & (stats.analysis == "order")]
    assert list(order.factor) == ["pos", "pos"]


def test_analyze_csv_reports_a_missing_column_clearly(tmp_path: Path) -> None:
    data = _write_csv(tmp_path / "long.csv")
    result = CliRunner().invoke(
        cli, ["analyze", "--csv", str(data), "--dv", "nope", "--within", "animal",
              "--subject", "who"],
    )  # fmt: skip
    assert result.exit_code == 2
    assert "column 'nope' is not in the data" in result.output
    result = CliRunner().invoke(cli, ["analyze", "--dv", "retch"])
    assert result.exit_code != 0 and "either --csv or --data-dir" in result.output
