"""Simulation sweeps of the evaluative learners against synthetic teachers (``simulate``).

Each (task, algo, seed) run trains a learner against the task's shipped SAC oracle
(optionally made noisy), writes its per-step CSV log as it goes and, when it finishes, its
own result row (``runs/<algo>_seed<k>.json``). A rerun skips finished runs and resumes
unfinished ones from their last checkpoint, so a sweep can run in chunks; ``summary.csv``,
``curves.csv`` (per-run curves at 1 % resolution) and the plots are rebuilt from whatever
has finished.

Layout under ``out/<task>/``: ``runs/``, ``logs/`` (per-step CSV while a run trains,
gzipped once it has finished), ``checkpoints/``, ``summary.csv``, ``curves.csv``,
``cumulative_reward.png``, ``reward_vs_queries.png``. ``runs/`` and ``logs/`` are what a
sweep needs to know what has finished: committed, they let a sweep resume on another
machine (only unfinished runs start again).

``ef-match`` runs EF at the query fraction that the DREF run of the same task, seed and
budget measured; the sweep therefore runs DREF first and reads the rate from its row.
"""

from __future__ import annotations

import csv
import gzip
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from learners.evaluative.config import (
    ConfigError,
    algo_order,
    check_algo,
    check_task,
    resolve_preset,
)
from learners.evaluative.strategies import (
    RANKED,
    EvaluativeAlgorithm,
    ProbabilisticQuery,
    algorithm,
)
from learners.profiles import PROFILES, profile

SUMMARY_COLUMNS = [
    "task",
    "algo",
    "seed",
    "steps",
    "cumulative_reward",
    "episodes",
    "successes",
    "misses",
    "success_rate",
    "feedback_fraction",
    "feedback_count",
    "queries",
    "no_feedback_count",
    "positive_feedback",
    "negative_feedback",
    "eval_mean_return",
    "eval_episodes",
    "train_successes",
    "abstract_states_seen",
    "query_probability",
    "oracle_rule",
    "preset",
    "overrides",
    "teacher",
    "task_rules",
    "scene_graph",
    "reward_scale",
    "wall_s",
]
LOG_COLUMNS = [
    "step",
    "episode",
    "reward",
    "cumulative_reward",
    "queries",
    "feedback",
    "no_feedback",
    "queried",
    "label",
    "done",
    "success",
    "miss",
]


class RunFile:
    """A file of a run, ``out/<task>/<folder>/<algo>_seed<k><suffix>`` (read on a spec)."""

    def __init__(self, folder: str, suffix: str) -> None:
        self.folder, self.suffix = folder, suffix

    def __get__(self, spec: RunSpec | None, owner: type | None = None) -> Any:
        if spec is None:  # read on the class itself
            return self
        return spec.task_dir / self.folder / f"{spec.key}{self.suffix}"


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    preset: a config name (``lunar-lander`` = Table 4, ``lunar-lander-cpu`` ...).
    overrides: EvaluativeConfig fields changed on top of the preset (from the CLI).
    mistake_prob / skip_prob: make the oracle a noisy teacher (0 = the plain oracle).
    checkpoint_every: env steps between checkpoints of an unfinished run.
    oracle_rule: the synthetic human's rule, ``sign-safe`` or ``authors`` (teachers.py).
    query_probability: ``ef-match``'s p (set by :func:`resolve_matched` from the DREF row).
    teacher: ``oracle`` (the task's shipped SAC oracle for the run's task rules) or
        ``exact`` (Reaching-Sim's optimal Q, ``learners.evaluative.exact``).
    oracle_file: an SB3 SAC zip that answers instead of the shipped oracle (``teacher``
        ``oracle`` only), e.g. one ``dualguide oracle-check`` did not accept, to measure what
        its labels do; its file name goes into the summary's ``teacher`` column.
    """

    task: str
    algo: str
    seed: int
    steps: int
    out_dir: str
    preset: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int = 10
    mistake_prob: float = 0.0
    skip_prob: float = 0.0
    checkpoint_every: int = 2_000
    oracle_rule: str = "sign-safe"
    query_probability: float | None = None
    teacher: str = "oracle"
    oracle_file: str | None = None

    @property
    def key(self) -> str:
        """``<algo>_seed<k>``: the name of the run's files."""
        return f"{self.algo}_seed{self.seed}"

    @property
    def task_dir(self) -> Path:
        """``out/<task>``."""
        return Path(self.out_dir) / self.task

    #: The finished run's result row.
    row_path = RunFile("runs", ".json")
    #: The per-step CSV log of a run that is training.
    log_path = RunFile("logs", ".csv")
    #: The per-step log of a finished run (gzipped).
    finished_log_path = RunFile("logs", ".csv.gz")
    #: The learner checkpoint of an unfinished run.
    checkpoint_path = RunFile("checkpoints", ".pt")


TEACHERS = ("oracle", "exact")
#: The tasks whose exact optimal Q the ``exact`` teacher uses (their profile's ``exact_teacher``).
EXACT_TASKS = tuple(p.name for p in PROFILES.values() if p.exact_teacher)

# Sweep conditions that are another algorithm with other settings: the authors' plain-SAC
# Reaching baseline ran at reward 10 per success while their feedback learners ran at 100.
CONDITION_ALIASES: dict[str, tuple[str, dict[str, Any]]] = {
    "sac-10": ("sac", {"reward_scale": 10.0}),
}


def learner_algo(condition: str) -> str:
    """The learner algorithm a sweep condition runs (itself unless it is an alias)."""
    return CONDITION_ALIASES.get(condition, (condition, {}))[0]


def make_teacher(spec: RunSpec) -> Any:
    """The run's synthetic human (None for plain SAC), wrapped in a noisy teacher if asked.

    ``oracle``: the shipped SAC oracle of the task and of the run's task rules
    (``oracle_path``), or the run's ``oracle_file``; ``exact``: Reaching-Sim's optimal Q.
    """
    from learners.evaluative.exact import ExactReachingTeacher
    from learners.evaluative.teachers import EFOracle, NoisyTeacher, oracle_path

    if not _entry(spec.algo).asks:
        return None
    if spec.oracle_file and spec.teacher != "oracle":
        raise ValueError(f"an oracle file answers as the teacher 'oracle', not {spec.teacher!r}")
    if spec.teacher == "exact":
        if not profile(spec.task).exact_teacher:
            raise ValueError(f"the exact teacher exists for {', '.join(EXACT_TASKS)} only")
        config = config_for(spec)
        oracle: Any = ExactReachingTeacher.for_rules(config.task_rules, gamma=config.gamma)
    elif spec.teacher == "oracle":
        rules = config_for(spec).task_rules
        path = spec.oracle_file or oracle_path(spec.task, rules)
        oracle = EFOracle.load(path, rule=spec.oracle_rule, seed=spec.seed)
    else:
        raise ValueError(f"unknown teacher {spec.teacher!r}; choose one of {', '.join(TEACHERS)}")
    if spec.mistake_prob or spec.skip_prob:
        return NoisyTeacher(oracle, spec.mistake_prob, spec.skip_prob, seed=spec.seed + 31)
    return oracle


def teacher_label(spec: RunSpec) -> str:
    """The summary's ``teacher`` column: the teacher, its oracle file if not the shipped
    one, its rule and its noise."""
    file = f"file={Path(spec.oracle_file).name}, " if spec.oracle_file else ""
    return (
        f"{spec.teacher}({file}rule={spec.oracle_rule}, mistake={spec.mistake_prob}, "
        f"skip={spec.skip_prob})"
    )


def _truncate_log(path: Path, last_step: int) -> None:
    """Keep the log rows up to the checkpoint's step (a resumed run rewrites the rest)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) <= last_step]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def config_for(spec: RunSpec) -> Any:
    """The learner configuration of a run: its preset, its overrides, ef-match's rate."""
    config = resolve_preset(spec.task, spec.preset).replace(**spec.overrides)
    alias = CONDITION_ALIASES.get(spec.algo)
    if alias is not None:
        config = config.replace(**alias[1])
    if _matched(spec.algo):
        config = config.replace(query_probability=spec.query_probability)
    return config


def _entry(condition: str) -> EvaluativeAlgorithm:
    """The registry entry of the algorithm a sweep condition runs."""
    return algorithm(learner_algo(condition))


def _matched(condition: str) -> bool:
    """Whether a sweep condition takes its rate from the same seed's ranked (DREF) run."""
    return _entry(condition).matched


# The reward per success of the 10k sweep on the appendix rules (results/evaluative/<task>/,
# scripts/fidelity_sweep.sh) is each profile's ``sweep_reward_scale``: 2.5 on Reaching and
# 25 on Placing, the units of the authors' plotting files, not the 100 their learners were
# paid (``authors_reward_scale``).


def fidelity_spec(task: str, algo: str, seed: int, steps: int, out_dir: str | Path) -> RunSpec:
    """A run of the 10k sweep on the appendix rules (``scripts/fidelity_sweep.sh``): the
    task's 10k preset, the authors' oracle rule and that sweep's reward per success
    (the profile's ``sweep_reward_scale``), what replays of its runs rebuild."""
    return RunSpec(
        task=task,
        algo=algo,
        seed=seed,
        steps=steps,
        out_dir=str(out_dir),
        preset=f"{task}-10k",
        oracle_rule="authors",
        overrides={"reward_scale": profile(task).sweep_reward_scale},
    )


def run_one(spec: RunSpec, progress: Any = None) -> dict[str, Any]:
    """Train one run (resuming from its checkpoint if any); returns its result row."""
    from learners.evaluative.learner import build_learner, load_learner

    started = time.time()
    for folder in ("runs", "logs", "checkpoints"):
        (spec.task_dir / folder).mkdir(parents=True, exist_ok=True)
    teacher = make_teacher(spec)
    if spec.checkpoint_path.exists():
        learner = load_learner(spec.checkpoint_path, teacher)
        _truncate_log(spec.log_path, learner.num_timesteps)
    else:
        learner = build_learner(
            spec.task, learner_algo(spec.algo), teacher, config_for(spec), seed=spec.seed
        )
        spec.log_path.unlink(missing_ok=True)
    new_log = not spec.log_path.exists()
    with open(spec.log_path, "a", newline="") as log_file:
        writer = csv.DictWriter(log_file, fieldnames=LOG_COLUMNS, extrasaction="ignore")
        if new_log:
            writer.writeheader()

        def on_step(record: dict[str, Any]) -> None:
            flags = ("queried", "done", "success", "miss")
            writer.writerow({**record, **{k: int(record[k]) for k in flags}})
            step = record["step"]
            if step % spec.checkpoint_every == 0 and step < spec.steps:
                log_file.flush()
                learner.save(spec.checkpoint_path)
            if progress is not None and step % 100 == 0:
                progress(spec.key, step)

        learner.learn(spec.steps, progress=on_step)
    mean_return, success_rate = learner.evaluate_policy(spec.eval_episodes)
    stats = learner.stats()
    with open(spec.log_path, "rb") as raw, gzip.open(spec.finished_log_path, "wb") as packed:
        packed.write(raw.read())
    row = {
        **{k: stats[k] for k in SUMMARY_COLUMNS if k in stats},
        **log_totals(spec.finished_log_path),
        "algo": spec.algo,
        "query_probability": learner.env.strategy.probability
        if isinstance(learner.env.strategy, ProbabilisticQuery)
        else None,
        "oracle_rule": "none" if teacher is None else spec.oracle_rule,
        "success_rate": success_rate,
        "eval_mean_return": mean_return,
        "eval_episodes": spec.eval_episodes,
        "preset": spec.preset or spec.task,
        "overrides": json.dumps(spec.overrides, sort_keys=True),
        "teacher": "none" if teacher is None else teacher_label(spec),
        "task_rules": learner.config.task_rules,
        "scene_graph": learner.config.scene_graph,
        "reward_scale": learner.config.reward_scale,
        "wall_s": round(time.time() - started, 1),
        "config": learner.config.to_dict(),
    }
    tmp = spec.row_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, indent=2, default=str))
    tmp.replace(spec.row_path)
    spec.checkpoint_path.unlink(missing_ok=True)
    spec.log_path.unlink(missing_ok=True)
    if progress is not None:
        progress(spec.key, spec.steps)
    return row


def plan(
    task: str,
    algos: list[str],
    seeds: list[int],
    steps: int,
    out_dir: str | Path,
    **spec_fields: Any,
) -> tuple[list[RunSpec], list[RunSpec]]:
    """(to run, already finished) runs of a sweep."""
    check_task(task)
    # Seed-major: a sweep cut short still has every condition for its first seeds.
    specs = [
        RunSpec(
            task,
            a if a in CONDITION_ALIASES else check_algo(a),
            s,
            steps,
            str(out_dir),
            **spec_fields,
        )
        for s in seeds
        for a in algos
    ]
    return [s for s in specs if not s.row_path.exists()], [s for s in specs if s.row_path.exists()]


def open_log(task_dir: Path, key: str) -> Any:
    """A run's per-step log for reading (the finished, gzipped one first), or None."""
    packed = task_dir / "logs" / f"{key}.csv.gz"
    if packed.exists():
        return gzip.open(packed, "rt", newline="")
    plain = task_dir / "logs" / f"{key}.csv"
    return open(plain, newline="") if plain.exists() else None


def log_totals(path: Path) -> dict[str, int]:
    """episodes, successes and misses of one run, counted from its per-step log.

    Logs written before the ``success``/``miss`` columns existed fall back to the reward:
    a positive reward at an episode's end is a success, a negative reward a miss (Placing's
    +1 / -1 at release; Reaching's +1 on arrival).
    """
    opener = gzip.open if path.suffix == ".gz" else open
    episodes = successes = misses = 0
    with opener(path, "rt", newline="") as f:
        for r in csv.DictReader(f):
            done = r["done"] == "1"
            episodes += done
            if "success" in r and r["success"] != "":
                successes += r["success"] == "1"
                misses += r["miss"] == "1"
            elif done:
                successes += float(r["reward"]) > 0
                misses += float(r["reward"]) < 0
    return {"episodes": episodes, "successes": successes, "misses": misses}


def read_rows(task_dir: Path) -> list[dict[str, Any]]:
    """Result rows of the finished runs under ``out/<task>`` (report order)."""
    rows = [json.loads(p.read_text()) for p in sorted((task_dir / "runs").glob("*.json"))]
    for row in rows:
        if "successes" not in row:  # a row from before the columns existed
            key = f"{row['algo']}_seed{row['seed']}"
            for name in (f"{key}.csv.gz", f"{key}.csv"):
                if (task_dir / "logs" / name).exists():
                    row.update(log_totals(task_dir / "logs" / name))
                    break
    return sorted(rows, key=lambda r: (algo_order(r["algo"]), r["seed"]))


def resolve_matched(spec: RunSpec) -> RunSpec:
    """An ``ef-match`` spec with p set to its DREF run's measured query fraction.

    The DREF run of the same task, seed and budget must have finished (its row exists);
    p = queries / steps of that run (``feedback_fraction``).
    """
    dref = replace(spec, algo=RANKED.name).row_path
    if not dref.exists():
        raise ConfigError(
            f"ef-match seed {spec.seed} needs the finished DREF run {dref}; "
            "include dref in the sweep (it runs first) or run it before"
        )
    row = json.loads(dref.read_text())
    if int(row["steps"]) != spec.steps:
        raise ConfigError(
            f"ef-match at {spec.steps} steps needs a DREF run of the same budget; "
            f"{dref} has {row['steps']} steps"
        )
    return replace(spec, query_probability=float(row["feedback_fraction"]))


def write_summary(task_dir: Path) -> Path:
    """Rebuild ``summary.csv`` from the finished runs."""
    path = task_dir / "summary.csv"
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(read_rows(task_dir))
    return path


def write_curves(task_dir: Path, points: int = 100) -> Path:
    """``curves.csv``: each finished run's cumulative reward and queries at ~1 % steps."""
    path = task_dir / "curves.csv"
    with open(path, "w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(["algo", "seed", "step", "cumulative_reward", "queries"])
        for row in read_rows(task_dir):
            f = open_log(task_dir, f"{row['algo']}_seed{row['seed']}")
            if f is None:
                continue
            every = max(1, int(row["steps"]) // points)
            with f:
                for r in csv.DictReader(f):
                    if int(r["step"]) % every == 0:
                        writer.writerow(
                            [
                                row["algo"],
                                row["seed"],
                                r["step"],
                                r["cumulative_reward"],
                                r["queries"],
                            ]
                        )
    return path


def report(task_dir: Path) -> None:
    """Summary, curves and plots of whatever has finished."""
    from experiments.evaluative.plots import plot_task

    write_summary(task_dir)
    curves = write_curves(task_dir)
    plot_task(curves, task_dir)


def simulate(
    task: str,
    algos: list[str],
    seeds: list[int],
    steps: int,
    out_dir: str | Path,
    workers: int = 1,
    ray_address: str | None = None,
    **spec_fields: Any,
) -> Path:
    """Run a sweep (skipping finished runs) with a progress bar; returns summary.csv's path.

    ray_address: run the sweep as Ray tasks (``"local"``: a local Ray; else a cluster's
    address); None: the local pool of ``workers`` processes.
    """
    from tqdm import tqdm

    from learners.evaluative.runner import make_runner

    todo, _ = plan(task, algos, seeds, steps, out_dir, **spec_fields)
    task_dir = Path(out_dir) / task
    task_dir.mkdir(parents=True, exist_ok=True)
    done_steps: dict[str, int] = {}
    bar = tqdm(total=steps * len(todo), desc=f"simulate {task}", unit="step")

    def on_progress(key: str, step: int) -> None:
        bar.update(step - done_steps.get(key, 0))
        done_steps[key] = step

    def on_result(spec: RunSpec, row: dict[str, Any]) -> None:
        on_progress(spec.key, spec.steps)
        bar.write(
            f"{task} {spec.key}: cumulative reward {row['cumulative_reward']:.1f}, "
            f"success {row['success_rate']:.2f}, queried {row['feedback_fraction']:.3f}"
        )
        report(task_dir)

    # DREF first: ef-match runs read their rate from the finished DREF rows.
    runner = make_runner(workers, ray_address)
    ranked = [s for s in todo if _entry(s.algo).by_rank]
    runner.run(run_one, ranked, on_result, on_progress)
    rest = [resolve_matched(s) if _matched(s.algo) else s for s in todo if s not in ranked]
    runner.run(run_one, rest, on_result, on_progress)
    bar.close()
    report(task_dir)
    return task_dir / "summary.csv"


__all__ = ["RunSpec", "asdict", "plan", "report", "run_one", "simulate"]
