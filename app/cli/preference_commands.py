"""Commands of the preference part: alignment sweeps and the downstream SAC check."""

from __future__ import annotations

from pathlib import Path

import typer

from app.cli._app import cli
from learners import catalog


def _split(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


@cli.command(catalog.PREFERENCE)
def preference(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim"),
    method: str = typer.Option(
        "drpl,drpl-ss,random_fragment,full_trajectory", help="comma-separated methods"
    ),
    seeds: int = typer.Option(5, min=1, help="seeds 0..N-1 per method"),
    queries: int | None = typer.Option(None, min=1, help="query budget (default: Table 5)"),
    out: Path | None = typer.Option(None, help="output folder (default results/preference/TASK)"),
    cache_dir: Path | None = typer.Option(None, help="pool cache folder (default ~/.cache)"),
    pool_size: int | None = typer.Option(None, min=2, help="pooled trajectories (Table 5: 120)"),
    mistake: float = typer.Option(
        0.0, min=0.0, max=1.0, help="rate of flipped answers (NoisyTeacher around the oracle)"
    ),
    beta: float | None = typer.Option(
        None, help="softmax rationality of a ScriptedPreferenceTeacher (default: exact oracle)"
    ),
    dimension_order: str = typer.Option("index", help="DRPL's dimension order: index or variance"),
) -> None:
    """Learn theta from a synthetic teacher; write alignment.csv, theta.csv/json and a plot."""
    from learners.preference import METHODS, TRUE_THETA, ScriptedPreferenceTeacher, preset
    from learners.preference.experiments import oracle_teacher, run_sweep, summary

    methods = _split(method)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise typer.BadParameter(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}")
    try:
        config = preset(task)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    if queries is not None:
        config = config.with_(queries=queries)
    if pool_size is not None:
        config = config.with_(pool_size=pool_size)
    if cache_dir is not None:
        config = config.with_(cache_dir=str(cache_dir))
    try:
        config = config.with_(dimension_order=dimension_order)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    out = out or Path("results/preference") / task
    factory = oracle_teacher
    if beta is not None:

        def factory(t: str, seed: int):
            return ScriptedPreferenceTeacher(
                TRUE_THETA[t], beta=beta, eps_mistake=mistake, seed=1000 + seed
            )

    elif mistake > 0:
        # The evaluative part's B-Pref style wrapper: the oracle's answer flipped at random.
        from learners.evaluative.teachers import NoisyTeacher

        def factory(t: str, seed: int):
            return NoisyTeacher(oracle_teacher(t, seed), mistake_prob=mistake, seed=1000 + seed)

    df = run_sweep(task, methods, list(range(seeds)), out, config=config, teacher_factory=factory)
    at = sorted({q for q in (10, 30, config.queries) if q <= config.queries})
    table = summary(df, at)
    for row in table.itertuples():
        typer.echo(f"{row.method:16s} q={row.queries:3d}  alignment {row.mean:.3f} +- {row.sd:.3f}")
    typer.echo(f"wrote {out / 'alignment.csv'} and {out / 'alignment.png'}")


@cli.command("preference-sac")
def preference_sac(
    task: str = typer.Option("reaching-sim", help="lunar-lander, reaching-sim or placing-sim"),
    method: str = typer.Option("drpl", help="the preference method that learns theta"),
    seeds: int = typer.Option(3, min=1, help="seeds 0..N-1"),
    steps: int = typer.Option(4000, min=100, help="SAC environment steps per run"),
    out: Path | None = typer.Option(None, help="output folder (default results/preference/TASK)"),
    rewards: str = typer.Option("learned,true", help="learned, true and/or task (env reward)"),
) -> None:
    """Train SAC on the learned reward and on the true reward; report task success."""
    from learners.preference import METHODS
    from learners.preference.downstream import run_downstream

    if method not in METHODS:
        raise typer.BadParameter(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    out = out or Path("results/preference") / task
    arms = tuple(_split(rewards))
    if not set(arms) <= {"learned", "true", "task"}:
        raise typer.BadParameter(f"rewards must be among learned, true, task; got {rewards}")
    results = run_downstream(task, method, list(range(seeds)), steps, out, rewards=arms)
    for r in results:
        typer.echo(
            f"{r.reward:18s} seed {r.seed} steps {r.steps}: success {r.success_rate:.2f}, "
            f"alignment {r.alignment if r.alignment is None else round(r.alignment, 3)}, "
            f"episode length {r.mean_episode_length:.1f}"
        )


@cli.command("preference-pool")
def preference_pool(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim"),
    size: int | None = typer.Option(None, min=2, help="trajectories (Table 5: 120)"),
    cache_dir: Path | None = typer.Option(None, help="pool cache folder (default ~/.cache)"),
) -> None:
    """Collect (or load) the task's cached trajectory pool, so that a study starts at once."""
    from learners.preference import load_or_collect_pool, preset

    config = preset(task)
    pool = load_or_collect_pool(
        task, size or config.pool_size, config.pool_seed, cache_dir, config.pool_horizon
    )
    steps = sum(len(t) for t in pool.trajectories)
    success = sum(t.success for t in pool.trajectories)
    typer.echo(f"{task}: {len(pool)} trajectories, {steps} steps, {success} successful")
