"""Commands of the preference part: alignment sweeps and the downstream SAC check."""

from __future__ import annotations

from pathlib import Path

import typer

from experiments._app import cli
from learners import catalog


def _split(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


@cli.command(catalog.PREFERENCE)
def preference(
    task: str = typer.Option(..., help="lunar-lander, reaching-sim or placing-sim"),
    method: str = typer.Option(
        "drpl,drpl-ss,random_fragment,full_trajectory", help="comma-separated methods"
    ),
    seeds: int = typer.Option(5, min=1, help="seeds per method (from --seed-start)"),
    seed_start: int = typer.Option(0, min=0, help="the first seed (seeds S..S+N-1)"),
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
    dimension_order: str = typer.Option(
        "index", help="DRPL's dimension order: index, variance or rarest (rarest feature first)"
    ),
    drpl_candidates: str = typer.Option(
        "differ", help="DRPL's candidate pairs: differ (along d) or isolate (along d only)"
    ),
    ray: str | None = typer.Option(
        None,
        metavar="[ADDRESS]",
        help="Run the runs as Ray tasks: --ray alone starts a local Ray; --ray ADDRESS "
        "(auto, HOST:PORT) joins a cluster.",
    ),
) -> None:
    """Learn theta from a synthetic teacher; write alignment.csv, theta.csv/json and a plot."""
    from experiments.preference.sweep import oracle_teacher, run_sweep, summary
    from learners.preference import METHODS, TRUE_THETA, ScriptedPreferenceTeacher, preset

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
        config = config.with_(dimension_order=dimension_order, drpl_candidates=drpl_candidates)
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

    seed_list = list(range(seed_start, seed_start + seeds))
    df = run_sweep(
        task, methods, seed_list, out, config=config, teacher_factory=factory, ray_address=ray
    )
    at = sorted({q for q in (10, 30, config.queries) if q <= config.queries})
    table = summary(df, at)
    for row in table.itertuples():
        typer.echo(f"{row.method:16s} q={row.queries:3d}  alignment {row.mean:.3f} +- {row.sd:.3f}")
    typer.echo(f"wrote {out / 'alignment.csv'} and {out / 'alignment.png'}")


@cli.command("preference-sac")
def preference_sac(
    task: str = typer.Option(catalog.REACHING_SIM.name, help=", ".join(catalog.TASK_NAMES)),
    method: str = typer.Option("drpl", help="the preference method that learns theta"),
    seeds: int = typer.Option(3, min=1, help="seeds 0..N-1"),
    steps: int = typer.Option(4000, min=100, help="SAC environment steps per run"),
    out: Path | None = typer.Option(None, help="output folder (default results/preference/TASK)"),
    rewards: str = typer.Option("learned,true", help="learned, true and/or task (env reward)"),
) -> None:
    """Train SAC on the learned reward and on the true reward; report task success."""
    from experiments.preference.downstream import run_downstream
    from learners.preference import METHODS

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
    ship: bool = typer.Option(
        False,
        "--ship",
        help="collect afresh and write the shipped pool + manifest in learners/preference/pools",
    ),
) -> None:
    """Load the task's pool (shipped, cached or collected now); ``--ship`` refreshes the shipped one."""
    from learners.preference import load_or_collect_pool, preset
    from learners.preference.pool import ship_pool

    config = preset(task)
    n = size or config.pool_size
    if ship:
        entry = ship_pool(task, n, config.pool_seed, config.pool_horizon)
        typer.echo(
            f"{task}: shipped {entry['file']} ({entry['bytes']} bytes, sha256 "
            f"{entry['sha256'][:12]}...): {entry['n']} trajectories, {entry['steps']} steps, "
            f"{entry['successes']} successful; commit it with manifest.json"
        )
        return
    pool = load_or_collect_pool(task, n, config.pool_seed, cache_dir, config.pool_horizon)
    steps = sum(len(t) for t in pool.trajectories)
    success = sum(t.success for t in pool.trajectories)
    typer.echo(f"{task}: {len(pool)} trajectories, {steps} steps, {success} successful")
