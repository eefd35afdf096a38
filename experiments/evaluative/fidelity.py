"""The fidelity tables of RESULTS.md: our sweep beside the authors' logged runs, step by step.

The authors' figures (DESIGN.md "The same runs at smaller budgets") are their logged
cumulative training rewards, rebuilt from ``rollout/ep_rew_mean``, mean of 5 seeds, at
2.5k / 5k / 10k / 20k steps. Ours come from each run's per-step log (``logs/<run>.csv.gz``)
at the same step counts, so the two are compared at matched budgets: orders and ratios,
not scales (their robosuite tasks ran at control_freq 20 with reward_scale 100).

Tables (Markdown): per condition and step count, mean ± sd and a 95 % t-interval of our
cumulative reward and cumulative successes beside the authors' reward; DREF's query
fraction per 1,000 steps; and paired comparisons across seeds (DREF vs ef-match, DREF vs
EF-100 %) with a paired t-test and the Wilcoxon signed-rank test.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from experiments.evaluative.paper import MATCHED_ORDER, PAPER_RATE, paper
from experiments.evaluative.plots import label
from experiments.evaluative.simulate import open_log, read_rows
from learners import catalog
from learners.evaluative.config import algo_order
from learners.evaluative.strategies import RANKED
from learners.profiles import profile


def authors_successes(task: str, algo: str, step: int) -> int | None:
    """The authors' mean cumulative successes of a condition at a step count, if rebuilt."""
    figures = paper(task)
    return None if figures is None else figures.successes.get(step, {}).get(algo)


def authors_reward(task: str, algo: str, step: int) -> float | None:
    """The authors' mean cumulative reward of a condition at a step count, if logged."""
    figures = paper(task)
    table = None if figures is None else figures.matched.get(step)
    if table is None:
        return None
    rate = profile(task).paper_rate
    key = PAPER_RATE if rate is not None and algo == catalog.ef_name(rate) else algo
    return float(table[MATCHED_ORDER.index(key)]) if key in MATCHED_ORDER else None


@dataclass(frozen=True)
class RunCurve:
    """One finished run's cumulative reward, successes and queries at each logged step."""

    algo: str
    seed: int
    steps: np.ndarray
    cumulative_reward: np.ndarray
    successes: np.ndarray
    queries: np.ndarray

    def at(self, step: int) -> tuple[float, float, float] | None:
        """(cumulative reward, successes, queries) after ``step`` steps, or None if shorter."""
        i = int(np.searchsorted(self.steps, step))
        if i >= len(self.steps) or self.steps[i] != step:
            return None
        return (
            float(self.cumulative_reward[i]),
            float(self.successes[i]),
            float(self.queries[i]),
        )


def read_curves(task_dir: Path) -> list[RunCurve]:
    """Every finished run's curve from its per-step log (runs without a log are skipped)."""
    curves = []
    for row in read_rows(task_dir):
        f = open_log(task_dir, f"{row['algo']}_seed{row['seed']}")
        if f is None:
            continue
        with f:
            rows = list(csv.DictReader(f))
        success = np.array([r.get("success") or "0" for r in rows], dtype=float)
        if "success" not in rows[0]:  # before the column: a positive end reward
            success = np.array(
                [float(r["done"] == "1" and float(r["reward"]) > 0) for r in rows], dtype=float
            )
        curves.append(
            RunCurve(
                algo=row["algo"],
                seed=int(row["seed"]),
                steps=np.array([int(r["step"]) for r in rows]),
                cumulative_reward=np.array([float(r["cumulative_reward"]) for r in rows]),
                successes=np.cumsum(success),
                queries=np.array([int(r["queries"]) for r in rows], dtype=float),
            )
        )
    return curves


def mean_sd_ci(values: list[float]) -> tuple[float, float, float, float]:
    """Mean, sample sd and the 95 % t-interval of the mean (sd and interval 0 for n = 1)."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if len(x) < 2:
        return mean, 0.0, mean, mean
    sd = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, len(x) - 1)) * sd / math.sqrt(len(x))
    return mean, sd, mean - half, mean + half


def _algos(curves: list[RunCurve]) -> list[str]:
    return sorted({c.algo for c in curves}, key=algo_order)


def matched_table(task: str, curves: list[RunCurve], steps: tuple[int, ...]) -> str:
    """Markdown: ours (mean ± sd [95 % CI]) beside the authors' at each step count."""
    lines = [
        "| condition | step | seeds | cumulative reward: mean ± sd [95 % CI] | successes: "
        "mean ± sd [95 % CI] | labels used (mean) | authors: cumulative reward "
        "| authors: successes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for algo in _algos(curves):
        for step in steps:
            points = [p for c in curves if c.algo == algo and (p := c.at(step)) is not None]
            if not points:
                continue
            reward, successes, queries = zip(*points, strict=True)
            r, rs, rlo, rhi = mean_sd_ci(list(reward))
            s, ss, slo, shi = mean_sd_ci(list(successes))
            theirs = authors_reward(task, algo, step)
            their_successes = authors_successes(task, algo, step)
            lines.append(
                f"| {label(algo)} | {step:,} | {len(points)} "
                f"| {r:.1f} ± {rs:.1f} [{rlo:.1f}, {rhi:.1f}] "
                f"| {s:.1f} ± {ss:.1f} [{slo:.1f}, {shi:.1f}] | {np.mean(queries):.0f} "
                f"| {'' if theirs is None else f'{theirs:g}'} "
                f"| {'' if their_successes is None else their_successes} |"
            )
    return "\n".join(lines)


def query_fraction_table(curves: list[RunCurve], algo: str = RANKED.name, block: int = 1000) -> str:
    """Markdown: the fraction of steps queried in each block of ``block`` steps, per seed."""
    runs = sorted((c for c in curves if c.algo == algo), key=lambda c: c.seed)
    if not runs:
        return ""
    last = int(min(c.steps[-1] for c in runs))
    edges = list(range(0, last + 1, block))
    header = " | ".join(f"{a // 1000}–{b // 1000}k" for a, b in zip(edges, edges[1:], strict=False))
    lines = [f"| seed | over the run | {header} |", "|" + " --- |" * (len(edges) + 1)]
    per_block: list[list[float]] = []
    for c in runs:
        queries = np.concatenate([[0.0], c.queries])  # queries after step 0, 1, ...
        fractions = [
            (queries[b] - queries[a]) / block for a, b in zip(edges, edges[1:], strict=False)
        ]
        per_block.append(fractions)
        cells = " | ".join(f"{100 * f:.1f} %" for f in fractions)
        lines.append(f"| {c.seed} | {100 * queries[last] / last:.1f} % | {cells} |")
    mean = np.mean(per_block, axis=0)
    overall = np.mean([np.concatenate([[0.0], c.queries])[last] / last for c in runs])
    cells = " | ".join(f"{100 * f:.1f} %" for f in mean)
    lines.append(f"| mean | {100 * overall:.1f} % | {cells} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class PairedTest:
    """A paired comparison of two conditions across the seeds both have."""

    a: str
    b: str
    metric: str
    seeds: tuple[int, ...]
    mean_difference: float
    t: float
    p_t: float
    p_wilcoxon: float

    def sentence(self) -> str:
        """One line for RESULTS.md."""
        n = len(self.seeds)
        head = f"{label(self.a)} − {label(self.b)} ({self.metric}, {n} paired seeds): "
        if n < 2:
            return f"{label(self.a)} vs {label(self.b)} ({self.metric}): fewer than 2 paired seeds"
        if not np.isfinite(self.mean_difference):
            return head + "a value is missing (nan); no test"
        if not np.isfinite(self.t):  # no spread in the differences: no t statistic
            if self.mean_difference == 0:
                return head + "identical on every seed (difference 0); no test"
            return (
                head + f"the same difference, {self.mean_difference:+.1f}, on every seed; no test"
            )
        return (
            head
            + f"mean difference {self.mean_difference:+.1f}; paired t({n - 1}) = {self.t:.2f}, "
            f"p = {self.p_t:.3f}; Wilcoxon signed-rank p = {self.p_wilcoxon:.3f}"
        )


def paired_test(curves: list[RunCurve], a: str, b: str, step: int, metric: str) -> PairedTest:
    """Paired t-test and Wilcoxon signed-rank of ``a`` - ``b`` at ``step`` over common seeds.

    metric: ``cumulative_reward`` or ``successes``. With 5 seeds the Wilcoxon test's
    smallest two-sided p is 0.0625: it can confirm a t-test's direction, never reach .05.
    """
    index = {"cumulative_reward": 0, "successes": 1}[metric]
    values: dict[str, dict[int, float]] = {a: {}, b: {}}
    for c in curves:
        if c.algo in values and (p := c.at(step)) is not None:
            values[c.algo][c.seed] = p[index]
    seeds = tuple(sorted(set(values[a]) & set(values[b])))
    diff = np.array([values[a][s] - values[b][s] for s in seeds])
    if len(seeds) < 2:
        return PairedTest(
            a, b, metric, seeds, float("nan"), float("nan"), float("nan"), float("nan")
        )
    t, p_t = stats.ttest_rel([values[a][s] for s in seeds], [values[b][s] for s in seeds])
    if np.all(diff == 0):
        p_w = 1.0
    else:
        p_w = float(stats.wilcoxon(diff, zero_method="zsplit").pvalue)
    return PairedTest(a, b, metric, seeds, float(diff.mean()), float(t), float(p_t), p_w)


def fidelity_section(task: str, task_dir: Path, steps: int = 10_000) -> str:
    """The Markdown of one task's fidelity subsection (tables and paired tests)."""
    curves = read_curves(task_dir)
    if not curves:
        return f"{task}: no finished runs under {task_dir}"
    matched = tuple(s for s in (2500, 5000, 10000, 20000) if s <= steps)
    parts = [matched_table(task, curves, matched), "", "DREF's query fraction per 1,000 steps:", ""]
    parts.append(query_fraction_table(curves))
    parts.append("")
    figures = paper(task)
    if figures is not None:
        rate = figures.dref_cumulative_rate
        parts.append(
            f"Authors' DREF: {figures.dref_early}; {100 * figures.dref_queried:.2f} % "
            "over the paper's full budget" + (f"; {rate}." if rate else ".")
        )
        parts.append("")
    for b in (catalog.EF_MATCH, catalog.ef_name(100)):
        for metric in ("cumulative_reward", "successes"):
            parts.append("- " + paired_test(curves, RANKED.name, b, steps, metric).sentence())
    return "\n".join(parts)
