"""clearmon's software version, as every process reports it (monitor info, MCAP metadata, the
API's OpenAPI document): the installed distribution's version.

``schemas`` is the one package every other may import, so the lookup lives here once.
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import PackageNotFoundError, version

__all__ = ["UNKNOWN_VERSION", "software_version"]

#: The version of a source tree that was never installed.
UNKNOWN_VERSION = "0.0.0+unknown"


@cache
def software_version() -> str:
    """The installed clearmon version (:data:`UNKNOWN_VERSION` when it is not installed)."""
    try:
        return version("clearmon")
    except PackageNotFoundError:
        return UNKNOWN_VERSION
