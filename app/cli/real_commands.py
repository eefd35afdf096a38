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
