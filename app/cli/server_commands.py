"""``dualguide serve``: the study server (a minimal page until the study server lands)."""

from pathlib import Path

import typer

from app.cli._app import cli


@cli.command()
def serve(
    host: str = typer.Option("127.0.0.1", help="Address to listen on."),
    port: int = typer.Option(8000, help="Port to listen on."),
    data_dir: Path = typer.Option(Path("data"), help="Folder for the database, clips, checkpoints."),
    demo: bool = typer.Option(False, help="Create a ready demo study on first start."),
) -> None:
    """Start the study server."""
    import uvicorn
    from fastapi import FastAPI
    from fastapi.responses import HTMLResponse

    web = FastAPI(title="dualguide")

    @web.get("/", response_class=HTMLResponse)
    def index() -> str:
        return "<h1>dualguide</h1><p>The study server is being built.</p>"

    uvicorn.run(web, host=host, port=port)
