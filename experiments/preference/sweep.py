"""Alignment sweeps: every (method, seed) run against a synthetic teacher, as CSV and plot.

Each finished (method, seed) run writes its own CSV under ``<out>/runs/`` at once; a rerun
skips finished runs, so a sweep can be stopped and resumed. The merged outputs:

- ``alignment.csv``: task, method, seed, queries, alignment (queries 0 = the prior);
- ``theta.csv``: task, method, seed, feature, theta, true_theta (the final estimate);
- ``theta.json``: feature names, true theta, and each run's final theta;
- ``alignment.png``: mean alignment vs queries per method with a +- 1 sd band.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from learners.preference.config import PreferenceConfig, preset
from learners.preference.features import TRUE_THETA
from learners.preference.learner import PreferenceLearner
from learners.preference.metrics import alignment
from learners.preference.teachers import PreferenceOracle
from learners.preference.trajectory import TrajectoryPool
from learners.teacher import Teacher

TeacherFactory = Callable[[str, int], Teacher]


def oracle_teacher(task: str, seed: int) -> Teacher:
    """The appendix's synthetic human with the task's documented true theta."""
    return PreferenceOracle(TRUE_THETA[task])


def run_one(
    task: str,
    method: str,
    seed: int,
    config: PreferenceConfig,
    pool: TrajectoryPool,
    teacher: Teacher,
    on_query: Callable[[], None] | None = None,
) -> tuple[pd.DataFrame, np.ndarray]:
    """One run: its alignment after every query (rows) and its final theta."""
    truth = TRUE_THETA[task]
    learner = PreferenceLearner(
        task, method, teacher, config, seed=seed, pool=pool, true_theta=truth
    )
    rows = [(0, alignment(learner.estimate(), truth))]

    def progress(info: dict) -> None:
        rows.append((info["queries"], info["alignment"]))
        if on_query:
            on_query()

    learner.run(progress)
    df = pd.DataFrame(rows, columns=["queries", "alignment"])
    df.insert(0, "seed", seed)
    df.insert(0, "method", method)
    df.insert(0, "task", task)
    return df, learner.estimate()


def run_sweep(
    task: str,
    methods: Sequence[str],
    seeds: Sequence[int],
    out: Path | str,
    config: PreferenceConfig | None = None,
    pool: TrajectoryPool | None = None,
    teacher_factory: TeacherFactory = oracle_teacher,
    show_progress: bool = True,
    ray_address: str | None = None,
) -> pd.DataFrame:
    """Run every (method, seed) not yet finished in ``out`` and write the merged outputs.

    ray_address: run the (method, seed) runs as Ray tasks (``"local"``: a local Ray, else
    a cluster's address; ``learners/evaluative/ray_runner.py``); the pool travels once
    through Ray's object store and each finished run's files are written here, by the
    driver, so no folder needs to be shared. None: one after the other in this process.
    """
    from learners.preference.pool import config_pool

    config = config or preset(task)
    out = Path(out)
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    todo = [
        (m, s)
        for m in methods
        for s in seeds
        if not (runs / f"{m}_seed{s}_q{config.queries}.csv").exists()
    ]
    if todo and pool is None:
        pool = config_pool(task, config, progress=show_progress)
    bar = tqdm(
        total=len(todo) * config.queries, desc=f"preference {task}", disable=not show_progress
    )

    def save(item: tuple[str, int], result: tuple[pd.DataFrame, np.ndarray]) -> None:
        method, seed = item
        df, theta = result
        stem = runs / f"{method}_seed{seed}_q{config.queries}"
        (stem.with_suffix(".json")).write_text(json.dumps({"theta": theta.tolist()}))
        df.to_csv(stem.with_suffix(".csv"), index=False)  # written last: marks the run done

    if ray_address:
        _run_on_ray(task, todo, config, pool, teacher_factory, ray_address, save, bar)
    for method, seed in [] if ray_address else todo:
        bar.set_postfix_str(f"{method} seed {seed}")
        result = run_one(
            task,
            method,
            seed,
            config,
            pool,
            teacher_factory(task, seed),
            on_query=lambda: bar.update(1),
        )
        save((method, seed), result)
    bar.close()
    return write_outputs(task, methods, seeds, out, config)


def _sweep_item(
    task: str,
    config: PreferenceConfig,
    pool: TrajectoryPool,
    teacher_factory: TeacherFactory,
    item: tuple[str, int],
    progress: Callable[[str, int], None],
) -> tuple[pd.DataFrame, np.ndarray]:
    """One (method, seed) run of a sweep as a runner's item (progress: queries so far)."""
    method, seed = item
    key, asked = f"{method}_seed{seed}", [0]

    def on_query() -> None:
        asked[0] += 1
        progress(key, asked[0])

    return run_one(task, method, seed, config, pool, teacher_factory(task, seed), on_query)


def _run_on_ray(
    task: str,
    todo: list[tuple[str, int]],
    config: PreferenceConfig,
    pool: TrajectoryPool | None,
    teacher_factory: TeacherFactory,
    ray_address: str,
    save: Callable[[tuple[str, int], tuple[pd.DataFrame, np.ndarray]], None],
    bar: tqdm,
) -> None:
    """The sweep's runs as Ray tasks; ``save`` writes each finished run's files here."""
    from functools import partial

    from learners.evaluative.runner import make_runner

    seen: dict[str, int] = {}

    def on_progress(key: str, queries: int) -> None:
        bar.update(queries - seen.get(key, 0))
        seen[key] = queries

    fn = partial(_sweep_item, task, config, pool, teacher_factory)
    make_runner(1, ray_address).run(fn, todo, save, on_progress)


def write_outputs(
    task: str, methods: Sequence[str], seeds: Sequence[int], out: Path, config: PreferenceConfig
) -> pd.DataFrame:
    """Merge the finished runs into alignment.csv, theta.csv, theta.json and the plot."""
    from learners.preference.features import feature_spec

    names = list(feature_spec(task).names)
    truth = TRUE_THETA[task]
    frames, theta_rows, thetas = [], [], {}
    for m in methods:
        for s in seeds:
            stem = out / "runs" / f"{m}_seed{s}_q{config.queries}"
            if not stem.with_suffix(".csv").exists():
                continue
            frames.append(pd.read_csv(stem.with_suffix(".csv")))
            theta = json.loads(stem.with_suffix(".json").read_text())["theta"]
            thetas.setdefault(m, {})[str(s)] = theta
            theta_rows += [
                (task, m, s, n, w, t) for n, w, t in zip(names, theta, truth, strict=True)
            ]
    df = (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=["task", "method", "seed", "queries", "alignment"])
    )
    df.to_csv(out / "alignment.csv", index=False)
    pd.DataFrame(
        theta_rows, columns=["task", "method", "seed", "feature", "theta", "true_theta"]
    ).to_csv(out / "theta.csv", index=False)
    (out / "theta.json").write_text(
        json.dumps(
            {"task": task, "feature_names": names, "true_theta": truth.tolist(), "runs": thetas},
            indent=1,
        )
    )
    if len(df):
        plot_alignment(df, out / "alignment.png", title=f"{task}: alignment vs queries")
    return df


def summary(df: pd.DataFrame, at: Sequence[int]) -> pd.DataFrame:
    """Mean and sd of alignment per method at the given query counts."""
    sel = df[df["queries"].isin(list(at))]
    g = sel.groupby(["method", "queries"])["alignment"]
    return pd.DataFrame({"mean": g.mean(), "sd": g.std(ddof=1), "n": g.count()}).reset_index()


def plot_alignment(df: pd.DataFrame, path: Path, title: str = "") -> None:
    """Mean alignment vs queries per method, with a +- 1 sd band (PNG, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for method, g in df.groupby("method", sort=False):
        stats = g.groupby("queries")["alignment"].agg(["mean", "std"]).fillna(0.0)
        ax.plot(stats.index, stats["mean"], label=method)
        ax.fill_between(
            stats.index, stats["mean"] - stats["std"], stats["mean"] + stats["std"], alpha=0.2
        )
    ax.set_xlabel("queries")
    ax.set_ylabel("alignment (cosine with true theta)")
    ax.set_ylim(-0.2, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title + f" (n = {df['seed'].nunique()} seeds)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def markdown_summary(results: Path | str, tasks: Sequence[str] | None = None) -> str:
    """A markdown table of alignment (mean +- sd) at 10, 30 and the Table 5 budget per task."""
    from learners.preference.config import METHODS, TASKS

    lines = [
        "| task | method | seeds | q = 10 | q = 30 | q = budget |",
        "|---|---|---|---|---|---|",
    ]
    for task in tasks or TASKS:
        path = Path(results) / task / "alignment.csv"
        if not path.exists():
            continue
        df = pd.read_csv(path)
        budget = preset(task).queries
        for method in [m for m in METHODS if m in set(df["method"])]:
            d = df[df["method"] == method]
            cells = []
            for q in (10, 30, budget):
                a = d[d["queries"] == q]["alignment"]
                cells.append(f"{a.mean():.3f} ± {a.std(ddof=1):.3f}" if len(a) else "—")
            lines.append(
                f"| {task} | {method} | {d['seed'].nunique()} | {cells[0]} | {cells[1]} | "
                f"{cells[2]} (q = {budget}) |"
            )
    return "\n".join(lines)
