"""The dashboard API: a stateless REST and web front end to the monitors, over Zenoh.

================== ===================================================================
``app``            :func:`create_app`, the FastAPI factory
``settings``       typed settings built by :func:`build_settings`: limits and timeouts
``deps``           dependencies: settings, the monitor client, auth, validated path ids
``zenoh_client``   the only module importing zenoh: queries and a cache of statuses
``replies``        what monitors answer, read: errors of an answer, the best of several replies
``queries``        what routes ask of monitors (machines, trend pages, whole series)
``cache``          a bearing's finished answers, void when its next record arrives
``historian``      the API's historian connection (``Settings.historian_url``), opened lazily
``models``         response models (pydantic) with OpenAPI examples: machines, trends,
                   comparisons, request bodies, probes; re-exports the two below
``health_models``  the health, evidence and health reset models; the health answer
                   derives from the records' :class:`schemas.health.BearingHealth`
``responses``      what routes share to answer: JSON writing, bodies, times, errors
``alarm_models``   response models of the alarms API (the notifiers' journal)
``security``       HTTP hardening: body size, origin, security headers, login limits
``errors``         the exception tree, mapped to 404 / 422 / 503
``routes/``        one router per resource (see :mod:`dashboard_api.routes`)
``static/``        the web dashboard (HTML, JS, CSS); the chart library comes from plotly
================== ===================================================================
"""

from dashboard_api.app import create_app
from dashboard_api.settings import Settings, build_settings

__all__ = ["Settings", "build_settings", "create_app"]
