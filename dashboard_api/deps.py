"""FastAPI dependencies: the settings, the monitor client, auth and validated path ids.

They are ``async``: none of them blocks, and FastAPI runs a plain ``def`` dependency in the
thread pool (one thread hop per dependency per request).
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request

from dashboard_api.errors import NotFound
from dashboard_api.settings import Settings
from dashboard_api.zenoh_client import MonitorClient
from schemas.ids import is_machine_id, is_part_id

#: Name of the cookie the dashboard's login form sets (HttpOnly, SameSite=Strict).
TOKEN_COOKIE = "clearmon_token"


async def get_settings(request: Request) -> Settings:
    """The app's settings (``app.state.settings``)."""
    return request.app.state.settings


async def get_client(request: Request) -> MonitorClient:
    """The app's monitor client (``app.state.client``)."""
    return request.app.state.client


def token_matches(given: str, settings: Settings) -> bool:
    """Whether ``given`` is the configured token (constant-time), or no token is set."""
    if settings.token is None:
        return True
    return hmac.compare_digest(given.encode("utf-8", "replace"), settings.token.encode())


def token_ok(request: Request, settings: Settings) -> bool:
    """Whether the request carries the configured token (header or cookie), or none is set."""
    if settings.token is None:
        return True
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    candidates = [given.strip()] if scheme.lower() == "bearer" else []
    cookie = request.cookies.get(TOKEN_COOKIE)
    if cookie:
        candidates.append(cookie)
    return any(token_matches(c, settings) for c in candidates)


async def require_token(
    request: Request, settings: Annotated[Settings, Depends(get_settings)]
) -> None:
    """Reject the request with 401 unless it carries the token (when one is configured)."""
    if not token_ok(request, settings):
        raise HTTPException(
            status_code=401,
            detail="missing or wrong bearer token",
            headers={"WWW-Authenticate": "Bearer"},
        )


async def machine_id(
    machine: Annotated[str, Path(description="machine id, e.g. paper-spur")],
) -> str:
    """The ``machine`` path segment; ids outside ``[a-z0-9_-]{1,64}`` are unknown (404).

    Validating here also keeps Zenoh wildcards (``*``, ``**``) out of key expressions.
    """
    if not is_machine_id(machine):
        raise NotFound(f"unknown machine {machine[:80]!r}")
    return machine


async def bearing_id(bearing: Annotated[str, Path(description="bearing id, e.g. B1")]) -> str:
    """The ``bearing`` path segment; ids outside ``[A-Za-z0-9_.-]{1,64}`` are unknown (404)."""
    if not is_part_id(bearing):
        raise NotFound(f"unknown bearing {bearing[:80]!r}")
    return bearing


SettingsDep = Annotated[Settings, Depends(get_settings)]
ClientDep = Annotated[MonitorClient, Depends(get_client)]
MachineDep = Annotated[str, Depends(machine_id)]
BearingDep = Annotated[str, Depends(bearing_id)]
