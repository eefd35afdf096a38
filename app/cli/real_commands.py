"""Commands of the real tasks: ``dualguide armsim`` runs the simulated arm for a demo."""

from __future__ import annotations

from pathlib import Path

import typer

from app.cli._app import cli


@cli.command("armsim")
def armsim(
    task: str = typer.Option("reaching", help="the scene: reaching | placing"),
    hostname: str = typer.Option("127.0.0.1", help="loopback address the arm answers on"),
    calibration: Path = typer.Option(
        Path("data/simulated-arm.json"), help="calibration file to write for the server"
    ),
    size: str = typer.Option("320x240", help="camera frame size WIDTHxHEIGHT"),
) -> None:
    """Run the simulated Franka arm (franky-sim) with a task's scene and an MJPEG camera.

    Writes a calibration file whose camera is the arm's stream; point the study server at
    it (``DUALGUIDE_ROBOT=FILE dualguide serve``) to run Reaching-Real / Placing-Real
    studies without a robot. Stops on Ctrl+C (the simulator is killed with this process).
    """
    import dataclasses
    import time

    from app.cli.sim_commands import _parse_size
    from sim.real.armsim import ArmSimError, SimulatedArm

    try:
        arm = SimulatedArm(task, hostname=hostname, size=_parse_size(size)).start()
    except ArmSimError as exc:
        raise typer.BadParameter(str(exc)) from exc
    try:
        cal = dataclasses.replace(arm.calibration, camera=arm.stream_url)
        cal.save(calibration)
        typer.echo(f"simulated arm ({task}) on {cal.hostname}; camera {arm.stream_url}")
        typer.echo(f"calibration written to {calibration}; run the server with")
        typer.echo(f"  DUALGUIDE_ROBOT={calibration} .venv/bin/dualguide serve")
        typer.echo("Ctrl+C stops the arm.")
        while arm.running:
            time.sleep(0.5)
        typer.echo("the simulated arm exited:\n" + "\n".join(arm.log[-10:]), err=True)
        raise typer.Exit(1)
    except KeyboardInterrupt:
        pass
    finally:
        arm.stop()


@cli.command("robot-pool")
def robot_pool(
    task: str = typer.Option(..., help="reaching-real or placing-real"),
    robot: Path | None = typer.Option(
        None, help="the arm's calibration file (default: the DUALGUIDE_ROBOT setting)"
    ),
    episodes: int = typer.Option(120, min=2, help="trajectories to collect (Table 5: 120)"),
    horizon: int | None = typer.Option(
        None, min=2, help="steps per trajectory (default: the twin's preset, 50 = 10 s)"
    ),
    seed: int = typer.Option(0, help="seed of the collection policies"),
    cache_dir: Path | None = typer.Option(
        None, help="the server's pool cache (default: its `cache` setting, ~/.cache/dualguide)"
    ),
    replace: bool = typer.Option(False, "--replace", help="collect a complete pool again"),
) -> None:
    """Collect a real task's preference pool on the robot, with camera clips (once per arm).

    The arm moves: random, goal-biased and scripted episodes of the task, each step through
    the task's safety rules (README, 'A real arm'); a person at the robot answers the reset
    prompts (Placing-Real: put the ball in the gripper). The pool is saved after every
    episode, so running the same command again after an interruption goes on where it
    stopped. Preference studies of the task need it (``learners.preference.robot_pool``).
    """
    from rich.progress import Progress

    import sim.real
    from app.core.config import Settings
    from learners.preference.config import preset
    from learners.preference.robot_pool import collect_robot_pool, robot_pool_path
    from sim.real import CalibrationError, RealArmError, configured_calibration

    if task not in sim.real.REAL_TASK_NAMES:
        raise typer.BadParameter(
            f"unknown real task {task!r}; one of {', '.join(sim.real.REAL_TASK_NAMES)}",
            param_hint="--task",
        )
    try:
        calibration = configured_calibration(robot)
    except CalibrationError as exc:
        raise typer.BadParameter(str(exc), param_hint="--robot") from exc
    if calibration is None:
        raise typer.BadParameter(
            "no robot: pass --robot FILE or set DUALGUIDE_ROBOT to its calibration file",
            param_hint="--robot",
        )
    if not calibration.camera:
        raise typer.BadParameter(
            "the calibration names no camera, and a preference pool's clips come from one: "
            "set its `camera` (a device index, a stream URL or a video file)",
            param_hint="--robot",
        )
    cache = cache_dir or Settings().cache
    horizon = horizon or preset(task).pool_horizon
    target = robot_pool_path(task, calibration.name, cache)
    if target.exists() and not replace:
        typer.echo(f"{task}: {target} holds this robot's pool already (--replace collects again)")
        return
    try:
        env = sim.real.make_real_task(task, calibration=calibration, max_episode_steps=horizon)
    except (RealArmError, CalibrationError, OSError) as exc:
        typer.echo(f"cannot connect to the robot {calibration.name!r}: {exc}", err=True)
        raise typer.Exit(1) from exc
    try:
        with Progress() as progress:
            bar = progress.add_task(f"{task} on {calibration.name}: trajectories", total=episodes)
            pool = collect_robot_pool(
                task,
                env,
                episodes,
                calibration.name,
                seed=seed,
                horizon=horizon,
                cache_dir=cache,
                replace=replace,
                progress=lambda done, total: progress.update(bar, completed=done, total=total),
            )
    except (RealArmError, ValueError) as exc:
        typer.echo(
            f"collection stopped: {exc}\nwhat was collected is kept; run the same command to go on",
            err=True,
        )
        raise typer.Exit(1) from exc
    finally:
        env.close()
    steps = sum(len(t) for t in pool.trajectories)
    successes = sum(t.success for t in pool.trajectories)
    typer.echo(
        f"{task} on {calibration.name}: {len(pool)} trajectories, {steps} steps, "
        f"{successes} successful -> {target}"
    )
