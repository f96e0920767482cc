"""The FastAPI application factory: :func:`create_app`."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from dashboard_api.cache import ResponseCache
from dashboard_api.deps import require_token
from dashboard_api.errors import ApiError
from dashboard_api.historian import HistorianHolder
from dashboard_api.models import READ_BODIES
from dashboard_api.routes import (
    alarms,
    changes,
    dashboard,
    events,
    evidence,
    health,
    machines,
    ops,
    trend,
)
from dashboard_api.security import (
    BodyLimit,
    LoginLimiter,
    SameOrigin,
    SecurityHeaders,
    TrustedHosts,
    trusted_hosts,
)
from dashboard_api.settings import Settings, build_settings
from dashboard_api.zenoh_client import MonitorClient, MonitorReplyError
from schemas.version import software_version

log = logging.getLogger(__name__)

DESCRIPTION = """Streaming condition monitoring of gearbox ball-bearing clearance (MSB-SE).

The API keeps no state of its own: every answer comes from the monitors over Zenoh (a
bearing's answers are reused until its next record arrives, for at most a few seconds).
Unknown machines, bearings and indicators are 404; bad parameters 422. When a token is
configured every route but `/healthz` needs `Authorization: Bearer <token>`. A `Host` header
naming no trusted host is 400, a state-changing request from another origin 403, a body over
the limit (64 KiB by default) 413.
"""


def create_app(
    settings: Settings | None = None,
    client: MonitorClient | None = None,
    *,
    session: Any = None,
    zenoh_config: Any = None,
) -> FastAPI:
    """Build the API.

    Parameters
    ----------
    settings : Settings, optional
        Default :func:`~dashboard_api.settings.build_settings()`.
    client : MonitorClient, optional
        A client owned by the caller. Otherwise one is made over ``session`` (the caller's
        open Zenoh session), or over a session opened at start-up from ``zenoh_config``
        (default: the loopback configuration of :mod:`service.zenoh_io`) and closed at
        shutdown.

    Returns
    -------
    fastapi.FastAPI
    """
    settings = settings or build_settings()
    owned: list[MonitorClient] = []
    if client is None and session is not None:
        client = MonitorClient(session, timeout_s=settings.query_timeout_s)
        owned.append(client)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if app.state.client is None:
            cfg = zenoh_config
            if cfg is None:
                from service.zenoh_io import TransportOptions, build_config

                cfg = build_config(TransportOptions())
            app.state.client = await run_in_threadpool(
                MonitorClient.open, cfg, settings.query_timeout_s
            )
            owned.append(app.state.client)
        try:
            yield
        finally:
            for c in owned:
                c.close()
            owned.clear()
            if app.state.historian is not None:
                app.state.historian.close()

    app = FastAPI(
        title="clearmon API",
        version=software_version(),
        description=DESCRIPTION,
        lifespan=lifespan,
        openapi_url=None,  # served below, behind the token like everything but /healthz
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.client = client
    app.state.cache = ResponseCache(settings.cache_s)
    app.state.historian = (
        HistorianHolder(settings.historian_url) if settings.historian_url is not None else None
    )

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    @app.exception_handler(MonitorReplyError)
    async def _monitor_error(request: Request, exc: MonitorReplyError) -> JSONResponse:
        log.warning("monitor error: %s", exc)
        return JSONResponse({"detail": f"monitor error: {exc}"[:2000]}, status_code=502)

    app.state.login_limiter = LoginLimiter(settings.login_attempts_per_minute)
    # added innermost first: the security headers wrap every refusal of the others
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(SameOrigin)
    app.add_middleware(TrustedHosts, allowed=trusted_hosts(settings.host, settings.allowed_hosts))
    app.add_middleware(SecurityHeaders, tls=settings.tls)

    guarded = [Depends(require_token)]
    app.include_router(ops.router)
    app.include_router(machines.router, dependencies=guarded)
    app.include_router(trend.router, dependencies=guarded)
    app.include_router(health.router, dependencies=guarded)
    app.include_router(changes.router, dependencies=guarded)
    app.include_router(evidence.router, dependencies=guarded)
    app.include_router(events.router, dependencies=guarded)
    app.include_router(alarms.router, dependencies=guarded)
    app.include_router(dashboard.build_router())

    generate = app.openapi

    def openapi_with_bodies() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = generate()
            schemas = spec.setdefault("components", {}).setdefault("schemas", {})
            for model in READ_BODIES:
                schemas.setdefault(
                    model.__name__,
                    model.model_json_schema(ref_template="#/components/schemas/{model}"),
                )
        return app.openapi_schema or generate()

    app.openapi = openapi_with_bodies  # type: ignore[method-assign]

    @app.get("/openapi.json", include_in_schema=False, dependencies=guarded)
    def openapi() -> JSONResponse:
        return JSONResponse(app.openapi())

    return app
