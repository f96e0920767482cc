"""The web dashboard: its page, its static files and the chart library from ``plotly``.

Only files present in the package's own ``static`` directory at start-up are served, by
exact name; the chart library is read from the installed ``plotly`` package (never copied
into the repository). Nothing else on disk is reachable.
"""

from __future__ import annotations

import importlib.util
import math
import re
from importlib import resources
from pathlib import Path
from urllib.parse import parse_qs

from fastapi import APIRouter, Depends, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response

from dashboard_api.deps import (
    TOKEN_COOKIE,
    SettingsDep,
    require_token,
    token_matches,
    token_ok,
)
from dashboard_api.errors import NotFound

_NAME_RE = re.compile(r"^[A-Za-z0-9_-]+\.(?:html|js|css|svg|png|ico)$")
_MEDIA = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".ico": "image/x-icon",
}

_LOGIN = """<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>clearmon: sign in</title><link rel="icon" href="data:,"></head>
<body style="font-family:sans-serif;margin:3em">
<h1>clearmon</h1><form method="post" action="/login">
<label>API token <input type="password" name="token" autofocus></label>
<button type="submit">Sign in</button></form>{msg}</body></html>"""


def static_files() -> dict[str, Path]:
    """The servable files of the package's ``static`` directory, by name."""
    root = Path(str(resources.files("dashboard_api") / "static"))
    if not root.is_dir():
        return {}
    return {p.name: p for p in root.iterdir() if p.is_file() and _NAME_RE.match(p.name)}


def plotly_js() -> Path | None:
    """``plotly/package_data/plotly.min.js`` of the installed plotly package, if any."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "package_data" / "plotly.min.js"
    return path if path.is_file() else None


def build_router() -> APIRouter:
    """A router over the static files found now (so nothing added later is served)."""
    files = static_files()
    chart = plotly_js()
    r = APIRouter(include_in_schema=False)

    @r.get("/", response_class=HTMLResponse)
    def index(request: Request, settings: SettingsDep) -> Response:
        if not token_ok(request, settings):
            return HTMLResponse(_LOGIN.format(msg=""), status_code=401)
        if "index.html" not in files:
            raise NotFound("the dashboard is not installed")
        return FileResponse(files["index.html"], media_type=_MEDIA[".html"])

    @r.post("/login")
    async def login(request: Request, settings: SettingsDep) -> Response:
        client = request.client.host if request.client else "unknown"
        wait = request.app.state.login_limiter.allow(client)
        if wait > 0:
            return HTMLResponse(
                _LOGIN.format(msg="<p>Too many attempts: wait a minute.</p>"),
                status_code=429,
                headers={"Retry-After": str(math.ceil(wait))},
            )
        body = await request.body()  # at most Settings.max_body_bytes (BodyLimit)
        token = parse_qs(body[:4096].decode("utf-8", "replace")).get("token", [""])[0]
        if settings.token is None:
            return RedirectResponse("/", status_code=303)
        if not token_matches(token, settings):
            return HTMLResponse(_LOGIN.format(msg="<p>Wrong token.</p>"), status_code=401)
        resp = RedirectResponse("/", status_code=303)
        resp.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict", secure=settings.tls)
        return resp

    @r.get("/static/{name}", dependencies=[Depends(require_token)])
    def static(name: str) -> Response:
        path = files.get(name)
        if path is None:
            raise NotFound(f"no static file {name[:80]!r}")
        return FileResponse(
            path, media_type=_MEDIA[path.suffix], headers={"Cache-Control": "no-cache"}
        )

    @r.get("/vendor/plotly.min.js", dependencies=[Depends(require_token)])
    def vendor_plotly() -> Response:
        if chart is None:
            raise NotFound("the chart library is missing: pip install plotly")
        return FileResponse(
            chart, media_type=_MEDIA[".js"], headers={"Cache-Control": "max-age=86400"}
        )

    return r


__all__ = ["build_router", "plotly_js", "static_files"]
