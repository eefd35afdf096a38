"""The API's description, for logged-in experimenters only (``/docs``, ``/openapi.json``).

FastAPI's own ``/docs`` is off: it is public, and Swagger UI needs inline script and a CDN,
which the Content-Security-Policy forbids. ``/docs`` here is a plain page listing every
route with its summary; ``/openapi.json`` is the full schema.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from app.deps import LoggedIn, templates

router = APIRouter(tags=["docs"], include_in_schema=False)


@router.get("/openapi.json")
def openapi_schema(request: Request, user: LoggedIn) -> dict[str, Any]:
    """The OpenAPI schema of this server."""
    return request.app.openapi()


@router.get("/docs", response_class=HTMLResponse)
def docs_page(request: Request, user: LoggedIn) -> HTMLResponse:
    """Every route of the API with its method and summary."""
    schema = request.app.openapi()
    routes = [
        {"method": method.upper(), "path": path, "summary": op.get("summary", "")}
        for path, methods in schema.get("paths", {}).items()
        for method, op in methods.items()
    ]
    return templates.TemplateResponse(request, "admin/docs.html", {"user": user, "routes": routes})
