"""Security headers on every answer (DESIGN.md "Security").

- ``Content-Security-Policy``: scripts only from this site's files (no inline script: page
  data travels in ``<script type="application/json" id="dg-data">``, which is not run),
  no plugins, no ``<base>``, forms post only here, and ``frame-ancestors 'none'`` (a
  participant page may be framed by the sources in ``frame_ancestors`` when configured).
  Inline style attributes stay allowed (progress bars are sized by them).
- ``X-Content-Type-Options: nosniff`` and ``X-Frame-Options: DENY`` (the older twin of
  frame-ancestors; left out where framing is configured).
- ``Referrer-Policy: no-referrer`` everywhere participants go (their token is in the URL);
  experimenter pages send ``same-origin``, because a browser sends ``Origin: null`` on a
  form post from a no-referrer page, and the CSRF check needs the real origin.
- ``Cache-Control: no-store`` on experimenter pages, their JSON and the CSV exports.
"""

from __future__ import annotations

from app.core.config import Settings
from app.core.limits import HTTPMiddleware, Message, Receive, Scope, Send

_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; media-src 'self'; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors {frames}"
)
_ADMIN_PREFIXES = ("/admin", "/docs", "/openapi.json")


def security_headers(path: str, settings: Settings) -> dict[str, str]:
    """The headers every answer to ``path`` carries."""
    admin = path == "/admin" or path.startswith(_ADMIN_PREFIXES)
    framed = path.startswith("/p/") and bool(settings.frame_ancestors.strip())
    headers = {
        "content-security-policy": _CSP.format(
            frames=settings.frame_ancestors.strip() if framed else "'none'"
        ),
        "x-content-type-options": "nosniff",
        "referrer-policy": "same-origin" if admin else "no-referrer",
    }
    if not framed:
        headers["x-frame-options"] = "DENY"
    if admin:
        headers["cache-control"] = "no-store"
    return headers


class SecurityHeadersMiddleware(HTTPMiddleware):
    """ASGI middleware adding ``security_headers`` (replacing a route's own Cache-Control
    on experimenter paths, keeping it elsewhere)."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        extra = security_headers(scope["path"], self.settings)

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {name.lower() for name, _ in message.get("headers", [])}
                headers = [
                    (n, v)
                    for n, v in message.get("headers", [])
                    if not (n.lower() == b"cache-control" and "cache-control" in extra)
                    and n.lower() != b"server"
                ]
                for name, value in extra.items():
                    if name == "cache-control" or name.encode() not in present:
                        headers.append((name.encode(), value.encode()))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)
