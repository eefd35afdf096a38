"""``dualguide preference`` runs a small sweep end to end and rejects bad input clearly."""

import pandas as pd
from typer.testing import CliRunner

from app.cli import cli


def _sweep(tmp_path, out, methods: str, *more: str) -> list[str]:  # noqa: ANN001
    """``dualguide preference`` on Lunar-Lander with a pool cache of the test's own."""
    return ["preference", "--task", "lunar-lander", "--method", methods, *more,
            "--cache-dir", str(tmp_path / "pools"), "--out", str(out)]  # fmt: skip


def test_preference_command_writes_alignment_csv(tmp_path):
    out = tmp_path / "out"
    args = _sweep(tmp_path, out, "drpl,full_trajectory", "--seeds", "2", "--queries", "4")
    result = CliRunner().invoke(cli, [*args, "--pool-size", "4"])
    assert result.exit_code == 0, result.output
    df = pd.read_csv(out / "alignment.csv")
    assert set(df["method"]) == {"drpl", "full_trajectory"}
    assert df.groupby(["method", "seed"]).size().eq(5).all()
    assert (out / "alignment.png").stat().st_size > 1000
    assert "drpl" in result.output and "alignment" in result.output


def test_preference_command_rejects_unknown_method(tmp_path):
    result = CliRunner().invoke(
        cli,
        ["preference", "--task", "reaching-sim", "--method", "drpl,bogus", "--out", str(tmp_path)],
    )
    assert result.exit_code != 0
    assert "bogus" in result.output


def test_preference_command_with_always_wrong_teacher_learns_the_opposite(tmp_path):
    out = tmp_path / "out"
    args = _sweep(tmp_path, out, "drpl", "--seeds", "1", "--queries", "12", "--pool-size", "6")
    result = CliRunner().invoke(cli, [*args, "--mistake", "1.0"])
    assert result.exit_code == 0, result.output
    df = pd.read_csv(out / "alignment.csv")
    assert df[df["queries"] == 12]["alignment"].iloc[0] < -0.5  # every answer was flipped
