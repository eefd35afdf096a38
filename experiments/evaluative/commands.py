"""Commands of the evaluative part: ``train-oracle``, ``eval-oracle``, ``simulate``.

Heavy imports (torch, SB3, robosuite) happen inside the commands so ``--help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from experiments._app import cli
from sim import catalog
from sim.catalog import TASK_NAMES


@cli.command("train-oracle")
def train_oracle_command(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim."),
    out: Path = typer.Option(Path("runs/oracles"), help="Folder for best/last zips and the log."),
    steps: int | None = typer.Option(None, help="Most env steps (default: the task's preset)."),
    seed: int = typer.Option(0, help="Seed of env and SAC."),
    resume: Path | None = typer.Option(None, help="An SB3 SAC zip to continue training."),
    ship: bool = typer.Option(False, help="Copy the best oracle into learners/evaluative/oracles."),
    task_rules: str = typer.Option(
        "appendix",
        help="'appendix' (shaped reward, this project's rules) or 'authors' (their way: sparse "
        "reward, their task rules, 150k steps; resumes from OUT/TASK-authors if stopped).",
    ),
    wide_starts: float = typer.Option(
        0.0,
        min=0.0,
        max=1.0,
        help="Reaching-Sim: the share of training episodes started at a uniform point of P "
        "outside the target (its folder then ends in -wideNN).",
    ),
    full_budget: bool = typer.Option(
        False,
        help="Train every step of the budget: no stop at the preset's target return or success "
        "rate (best.zip is still the best evaluation; the folder then ends in -full).",
    ),
) -> None:
    """Train the SAC oracle (synthetic human) of a task."""
    from experiments.evaluative.oracle_training import train_oracle

    try:
        config, folder = oracle_config(task, out, task_rules, steps, wide_starts, full_budget)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    result = train_oracle(task, folder, config, seed=seed, resume=resume, ship=ship)
    typer.echo(f"best: {result['best']}")


def oracle_config(
    task: str,
    out: Path,
    task_rules: str = "appendix",
    steps: int | None = None,
    wide_starts: float = 0.0,
    full_budget: bool = False,
) -> tuple[Any, Path]:
    """``train-oracle``'s settings and folder for its options (ValueError: a bad combination)."""
    import dataclasses

    from experiments.evaluative.oracle_training import AUTHORS_ORACLE_PRESETS, ORACLE_PRESETS

    if task_rules == "authors":
        if task not in AUTHORS_ORACLE_PRESETS:
            raise ValueError(f"no authors' oracle preset for {task}")
        config, folder = AUTHORS_ORACLE_PRESETS[task], out / f"{task}-authors"
    elif task_rules == "appendix":
        if task not in ORACLE_PRESETS:
            raise ValueError(f"no oracle preset for {task}")
        config, folder = ORACLE_PRESETS[task], out / task
    else:
        raise ValueError("--task-rules must be 'appendix' or 'authors'")
    if steps is not None:
        config = dataclasses.replace(config, total_steps=steps)
    if wide_starts:
        if task != "reaching-sim":
            raise ValueError("--wide-starts exists for reaching-sim only")
        config = dataclasses.replace(config, wide_starts=wide_starts)
        folder = folder.with_name(f"{folder.name}-wide{round(wide_starts * 100):02d}")
    if full_budget:
        config = dataclasses.replace(config, target_return=None, target_success=None)
        folder = folder.with_name(f"{folder.name}-full")
    return config, folder


@cli.command("eval-oracle")
def eval_oracle_command(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim."),
    episodes: int = typer.Option(20, help="Evaluation episodes."),
    path: Path | None = typer.Option(None, help="Oracle zip (default: the shipped one)."),
) -> None:
    """Mean return and success rate of an oracle's deterministic policy (task reward)."""
    from stable_baselines3 import SAC

    from experiments.evaluative.oracle_training import evaluate_oracle
    from learners.evaluative.teachers import oracle_path

    model = SAC.load(path or oracle_path(task), device="cpu")
    typer.echo(evaluate_oracle(model, task, episodes))


def _overrides(**fields: object) -> dict[str, object]:
    """Config fields given on the command line (None = keep the preset's)."""
    out: dict[str, object] = {}
    for name, value in fields.items():
        if value is None:
            continue
        if name in ("net_arch", "human_net_arch"):
            value = [int(x) for x in str(value).split(",") if x]
        out[name] = value
    return out


@cli.command("simulate")
def simulate_command(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim."),
    algo: str = typer.Option("dref,ef-100,ef-50,ef-25,sac", help="Comma-separated conditions."),
    seeds: int = typer.Option(5, help="Number of seeds (seed-start .. seed-start + N - 1)."),
    seed_start: int = typer.Option(0, help="First seed."),
    steps: int = typer.Option(..., help="Training env steps per run."),
    out: Path = typer.Option(Path("runs/evaluative"), help="Output folder (out/<task>/...)."),
    preset: str | None = typer.Option(
        None, help="Config preset: the task name (Table 4) or e.g. lunar-lander-cpu."
    ),
    workers: int = typer.Option(1, help="Parallel worker processes."),
    ray: str | None = typer.Option(
        None,
        metavar="[ADDRESS]",
        help="Run the runs as Ray tasks: --ray alone starts a local Ray; --ray ADDRESS "
        "(auto, HOST:PORT) joins a cluster. --workers is then ignored (one CPU per run).",
    ),
    eval_episodes: int = typer.Option(10, help="Episodes to evaluate each final policy."),
    mistake: float = typer.Option(0.0, help="Noisy teacher: probability of a flipped answer."),
    skip: float = typer.Option(0.0, help="Noisy teacher: probability of no feedback."),
    checkpoint_every: int = typer.Option(2000, help="Steps between checkpoints of a run."),
    learning_rate: float | None = typer.Option(None, help="Override: learning rate."),
    buffer_size: int | None = typer.Option(None, help="Override: replay buffer size."),
    batch_size: int | None = typer.Option(None, help="Override: batch size."),
    gradient_steps: int | None = typer.Option(None, help="Override: gradient steps per env step."),
    net_arch: str | None = typer.Option(None, help="Override: hidden layers, e.g. 64,64."),
    human_net_arch: str | None = typer.Option(None, help="Override: human critic layers."),
    learning_starts: int | None = typer.Option(None, help="Override: random warm-up steps."),
    lambda_h: float | None = typer.Option(None, help="Override: human feedback weight lambda."),
    rank_threshold: int | None = typer.Option(None, help="Override: DREF rank threshold k."),
    ucb_c: float | None = typer.Option(None, help="Override: DREF exploration constant c."),
    tau: float | None = typer.Option(None, help="Override: SAC's target smoothing tau."),
    reward_scale: str | None = typer.Option(
        None, help="Factor on the task reward SAC learns from: a number, or 'authors'."
    ),
    oracle_rule: str = typer.Option(
        "sign-safe", help="Synthetic human: 'sign-safe' (shipped) or 'authors' (raw Eq. 1)."
    ),
    dref_state: str | None = typer.Option(
        None, help="DREF's g from the obs 'after' the step (authors) or 'before' it."
    ),
    dref_no_feedback: str | None = typer.Option(
        None, help="A 'no feedback' answer: 'count' in n, N, aRPE (authors) or 'ignore'."
    ),
    dref_rank_over: str | None = typer.Option(
        None, help="DREF's rank over states with 'feedback' (authors) or all 'seen'."
    ),
    actor_objective: str | None = typer.Option(
        None, help="'min-of-mix' (authors) or 'mix-of-mins' (earlier)."
    ),
    earlier_rules: bool = typer.Option(
        False, help="This project's rules before the authors' (all four DREF/actor options)."
    ),
    task_rules: str | None = typer.Option(
        None,
        help="Robot task rules: 'appendix' (default) or 'authors' (their start, horizon, "
        "success and reward).",
    ),
    scene_graph: str | None = typer.Option(
        None, help="Abstract state: 'appendix' (Tables 1-3) or 'authors' (Placing's 36 cells)."
    ),
    teacher: str = typer.Option(
        "oracle",
        help="Synthetic human: 'oracle' (the shipped SAC oracle of the task rules) or "
        "'exact' (Reaching-Sim's optimal Q).",
    ),
    oracle_file: Path | None = typer.Option(
        None,
        help="An SB3 SAC zip that answers instead of the shipped oracle (--teacher oracle), "
        "e.g. one oracle-check did not accept; its name goes into summary.csv's teacher.",
    ),
) -> None:
    """Run EF/DREF/SAC against the task's oracle: per-step logs, summary.csv and plots.

    Conditions: dref, sac, ef-<p> (ef-100, ef-1.6 ...), ef-match (EF at the rate the DREF
    run of the same seed measured; the sweep runs DREF first).
    """
    from experiments.evaluative.simulate import simulate
    from learners.evaluative.config import AUTHORS_REWARD_SCALE, ConfigError, resolve_preset
    from learners.evaluative.teachers import ORACLE_RULES

    def choice(name: str, value: str | None, options: dict[str, object]) -> object:
        if value is None:
            return None
        if value not in options:
            raise typer.BadParameter(f"--{name} must be one of {', '.join(options)}")
        return options[value]

    if oracle_rule not in ORACLE_RULES:
        raise typer.BadParameter(f"--oracle-rule must be one of {', '.join(ORACLE_RULES)}")
    from experiments.evaluative.simulate import EXACT_TASKS, TEACHERS

    if teacher not in TEACHERS:
        raise typer.BadParameter(f"--teacher must be one of {', '.join(TEACHERS)}")
    if teacher == "exact" and task not in EXACT_TASKS:
        raise typer.BadParameter(f"--teacher exact exists for {', '.join(EXACT_TASKS)} only")
    if oracle_file is not None:
        if teacher != "oracle":
            raise typer.BadParameter("--oracle-file answers as --teacher oracle only")
        if not oracle_file.is_file():
            raise typer.BadParameter(f"no oracle file at {oracle_file}", param_hint="--oracle-file")
    scale: float | None = None
    if reward_scale == "authors":
        scale = AUTHORS_REWARD_SCALE.get(task)
    elif reward_scale is not None:
        try:
            scale = float(reward_scale)
        except ValueError:
            raise typer.BadParameter("--reward-scale must be a number or 'authors'") from None
    rules: dict[str, object] = {}
    if earlier_rules:
        rules = dict(
            dref_state="before",
            dref_count_no_feedback=False,
            dref_rank_over_feedback=False,
            actor_objective="mix-of-mins",
        )

    overrides = _overrides(
        learning_rate=learning_rate,
        buffer_size=buffer_size,
        batch_size=batch_size,
        gradient_steps=gradient_steps,
        net_arch=net_arch,
        human_net_arch=human_net_arch,
        learning_starts=learning_starts,
        lambda_h=lambda_h,
        rank_threshold=rank_threshold,
        ucb_c=ucb_c,
        tau=tau,
        reward_scale=scale,
        dref_state=choice("dref-state", dref_state, {"after": "after", "before": "before"}),
        dref_count_no_feedback=choice(
            "dref-no-feedback", dref_no_feedback, {"count": True, "ignore": False}
        ),
        dref_rank_over_feedback=choice(
            "dref-rank-over", dref_rank_over, {"feedback": True, "seen": False}
        ),
        actor_objective=choice(
            "actor-objective",
            actor_objective,
            {"min-of-mix": "min-of-mix", "mix-of-mins": "mix-of-mins"},
        ),
        task_rules=choice("task-rules", task_rules, {"appendix": "appendix", "authors": "authors"}),
        scene_graph=choice(
            "scene-graph", scene_graph, {"appendix": "appendix", "authors": "authors"}
        ),
    )
    overrides = {**rules, **overrides}
    try:
        resolve_preset(task, preset).replace(**overrides)  # a bad value fails here, not mid-sweep
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from None
    summary = simulate(
        task,
        [a.strip() for a in algo.split(",") if a.strip()],
        list(range(seed_start, seed_start + seeds)),
        steps,
        out,
        workers=workers,
        ray_address=ray,
        preset=preset,
        overrides=overrides,
        eval_episodes=eval_episodes,
        mistake_prob=mistake,
        skip_prob=skip,
        checkpoint_every=checkpoint_every,
        oracle_rule=oracle_rule,
        teacher=teacher,
        oracle_file=None if oracle_file is None else str(oracle_file.resolve()),
    )
    typer.echo(f"summary: {summary}")


@cli.command("evaluative-report")
def evaluative_report_command(
    runs: Path = typer.Option(Path("runs/evaluative"), help="The simulate --out folder."),
    results: Path = typer.Option(Path("results/evaluative"), help="Where to publish."),
    task: list[str] = typer.Option(list(TASK_NAMES), help="Tasks to publish."),
    fidelity: bool = typer.Option(
        False, help="Print the matched-budget tables beside the authors' runs and paired tests."
    ),
    steps: int = typer.Option(10_000, help="Budget of the paired tests (--fidelity)."),
) -> None:
    """Rebuild a sweep's summary/plots, copy them to results/ and print the Markdown tables."""
    from experiments.evaluative.fidelity import fidelity_section
    from experiments.evaluative.report import publish, table
    from experiments.evaluative.simulate import report

    for name in task:
        if not (runs / name / "runs").exists():
            typer.echo(f"{name}: no finished runs under {runs / name}")
            continue
        report(runs / name)
        summary = publish(runs, results, name)
        if fidelity:
            typer.echo(f"\n### {name}\n\n{fidelity_section(name, runs / name, steps)}")
        else:
            typer.echo(f"\n### {name}\n\n{table(summary)}")


@cli.command("oracle-check")
def oracle_check_command(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim."),
    path: Path | None = typer.Option(
        None, help="Oracle zip (default: the shipped one of the task rules)."
    ),
    task_rules: str = typer.Option("authors", help="Task rules of the oracle and the learner."),
    oracle_rule: str = typer.Option("authors", help="The oracle's rule: 'authors' or 'sign-safe'."),
    steps: int = typer.Option(4_000, help="The EF-100 % learner's steps (the last window's end)."),
    early: str = typer.Option("1:1000", help="Early window of learner steps, FROM:TO."),
    late: str = typer.Option("3001:4000", help="Late window of learner steps, FROM:TO."),
    sample: int = typer.Option(150, help="Labels scored per window."),
    seed: int = typer.Option(0, help="Seed of the learner, the oracle's draws and the sample."),
    write: bool = typer.Option(
        True, help="Store the figures in the oracle's JSON manifest (shipped oracles only)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Also write the figures here."),
    rollout_cap: int | None = typer.Option(
        None, help="Most steps of one Monte-Carlo rollout (default: the task's, its profile's)."
    ),
) -> None:
    """Label accuracy of a task's oracle against a Monte-Carlo ground truth on the states an
    EF-100 % learner visits (accepted at >= 0.9 in both windows)."""
    from experiments.evaluative.oracle_check import (
        CheckSettings,
        format_figures,
        oracle_check,
        write_manifest,
    )
    from learners.evaluative.teachers import ORACLE_RULES, oracle_path

    if oracle_rule not in ORACLE_RULES:
        raise typer.BadParameter(f"--oracle-rule must be one of {', '.join(ORACLE_RULES)}")
    if task_rules not in ("appendix", "authors"):
        raise typer.BadParameter("--task-rules must be 'appendix' or 'authors'")

    def window(text: str, name: str) -> tuple[int, int]:
        try:
            lo, hi = (int(v) for v in text.split(":"))
        except ValueError:
            raise typer.BadParameter(f"--{name} must be FROM:TO, got {text!r}") from None
        if not 1 <= lo <= hi <= steps:
            raise typer.BadParameter(f"--{name} must lie within 1..{steps}, got {text!r}")
        return lo, hi

    settings = CheckSettings(
        windows=(window(early, "early"), window(late, "late")),
        steps=steps,
        sample=sample,
        rollout_cap=rollout_cap,
        seed=seed,
        oracle_rule=oracle_rule,
        task_rules=task_rules,
    )
    figures = oracle_check(task, settings, oracle_file=path)
    typer.echo(format_figures(figures))
    if json_out is not None:
        import json

        json_out.write_text(json.dumps(figures, indent=2) + "\n")
    rules = catalog.task(task).rules_for(task_rules)
    if write and path is None:
        typer.echo(f"figures stored in {write_manifest(oracle_path(task, rules), figures)}")
