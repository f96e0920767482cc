"""Zenoh key expressions of clearmon, in one place.

==============================================  =============================================
``clearmon/<machine>/<sensor>/frames``          accelerometer frames (:mod:`schemas.frames`)
``clearmon/<machine>/<bearing>/indicators``     :class:`~schemas.records.IndicatorRecord` JSON
``clearmon/<machine>/<bearing>/trend``          queryable: parameters ``indicator`` (or a
                                                health series), ``sensor``, ``start_ns``,
                                                ``end_ns``, ``limit``, ``offset``; replies
                                                :class:`~schemas.records.TrendReply`
``clearmon/<machine>/<bearing>/evidence``       queryable: the bearing's latest evidence
                                                snapshot (an
                                                :class:`~schemas.evidence.EvidenceRecord`),
                                                ``time_ns`` (the one at or before), ``latest``
                                                (of the latest window, computed if needed),
                                                ``summary`` (its diagnosis only)
``clearmon/<machine>/@status/<monitor>``        :class:`~schemas.records.MonitorStatus` JSON,
                                                published periodically and on change
``clearmon/<machine>/@monitor/<monitor>/info``  queryable: the machine config (TOML) and the
                                                monitor's algorithm parameters
``clearmon/<machine>/@alive/<monitor>``         liveliness token held while a monitor runs
``clearmon/@notify/<notifier>/alarms``          queryable of a notifier: its alarms and journal
                                                (:class:`~schemas.alarms.AlarmList`)
``clearmon/@notify/<notifier>/ack``, ``/shelve`` queryables: an
                                                :class:`~schemas.alarms.AlarmCommand` payload,
                                                :class:`~schemas.alarms.AlarmCommandReply`
``clearmon/@notify/<notifier>/@alive``          liveliness token held while a notifier runs
==============================================  =============================================

``clearmon/<machine>/@monitor/<monitor>/health_reset`` (:func:`health_reset`) is a queryable
whose query payload is a :class:`~schemas.records.HealthReset` JSON; each monitor replies a
:class:`~schemas.records.HealthResetReply` JSON.

Segments starting with ``@`` cannot collide with sensor or bearing ids, which are
``[A-Za-z0-9_.-]+`` (:mod:`schemas.ids`).
"""

from __future__ import annotations

ROOT = "clearmon"


def frames(machine: str, sensor: str = "*") -> str:
    """Key of a sensor's frames (``*`` for every sensor)."""
    return f"{ROOT}/{machine}/{sensor}/frames"


def indicators(machine: str, bearing: str = "*") -> str:
    """Key of a bearing's indicator records (``*`` for every bearing)."""
    return f"{ROOT}/{machine}/{bearing}/indicators"


def trend(machine: str, bearing: str = "*") -> str:
    """Key of a bearing's trend queryable."""
    return f"{ROOT}/{machine}/{bearing}/trend"


def evidence(machine: str, bearing: str = "*") -> str:
    """Key of a bearing's evidence queryable (snapshots of spectra, markers and diagnosis)."""
    return f"{ROOT}/{machine}/{bearing}/evidence"


def status(machine: str = "*", monitor: str = "*") -> str:
    """Key of a monitor's status messages."""
    return f"{ROOT}/{machine}/@status/{monitor}"


def monitor_info(machine: str = "*", monitor: str = "*") -> str:
    """Key of a monitor's info queryable (config and parameters)."""
    return f"{ROOT}/{machine}/@monitor/{monitor}/info"


def alive(machine: str = "*", monitor: str = "*") -> str:
    """Key of a monitor's liveliness token."""
    return f"{ROOT}/{machine}/@alive/{monitor}"


def health_reset(machine: str, monitor: str = "*") -> str:
    """Queryable of a monitor that restarts a bearing's health baseline (after a repair)."""
    return f"{ROOT}/{machine}/@monitor/{monitor}/health_reset"


def notify_alarms(notifier: str = "*") -> str:
    """Queryable of a notifier's alarms and their journal (``*``: every notifier)."""
    return f"{ROOT}/@notify/{notifier}/alarms"


def notify_ack(notifier: str = "*") -> str:
    """Queryable of a notifier that acknowledges an alarm."""
    return f"{ROOT}/@notify/{notifier}/ack"


def notify_shelve(notifier: str = "*") -> str:
    """Queryable of a notifier that shelves an alarm until a time."""
    return f"{ROOT}/@notify/{notifier}/shelve"


def notify_alive(notifier: str = "*") -> str:
    """Key of a notifier's liveliness token."""
    return f"{ROOT}/@notify/{notifier}/@alive"


def split(key: str) -> list[str]:
    """Split a concrete key into its segments (``clearmon/m/B1/trend`` -> 4 parts)."""
    return str(key).split("/")
