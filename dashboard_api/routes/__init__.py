"""One router per resource.

============== ========================================================================
``machines``   ``/api/machines``, ``/api/machines/{machine}``
``trend``      trend pages, per-bearing monotonicity, the Table 11 comparison
``health``     ``/api/machines/{machine}/bearings/{bearing}/health`` and ``.../health/reset``
``evidence``   ``/api/machines/{machine}/bearings/{bearing}/evidence`` (spectra, diagnosis)
``alarms``     ``/api/alarms``: the notifiers' alarms, journal, acknowledgement, shelving
``changes``    ``.../bearings/{bearing}/state-changes`` (historian, else the monitors)
``events``     ``/api/machines/{machine}/events`` (Server-Sent Events)
``ops``        ``/healthz``, ``/readyz``, ``/metrics``
``dashboard``  the web dashboard: ``/``, its static files and the chart library
============== ========================================================================
"""
