"""The dashboard API: a stateless REST and web front end to the monitors, over Zenoh.

================== ===================================================================
``app``            :func:`create_app`, the FastAPI factory
``settings``       typed settings built by :func:`build_settings`: limits and timeouts
``deps``           dependencies: settings, the monitor client, auth, validated path ids
``zenoh_client``   the only module importing zenoh: queries and a cache of statuses
``queries``        what routes ask of monitors (machines, trend pages, whole series)
``health``         ISO 10816-3 zones (the health itself comes from the monitors)
``models``         response models (pydantic) with OpenAPI examples
``errors``         the exception tree, mapped to 404 / 422 / 503
``routes/``        one router per resource (see :mod:`dashboard_api.routes`)
``static/``        the web dashboard (HTML, JS, CSS); the chart library comes from plotly
================== ===================================================================
"""

from dashboard_api.app import create_app
from dashboard_api.settings import Settings, build_settings

__all__ = ["Settings", "build_settings", "create_app"]
