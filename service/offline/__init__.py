"""Offline tools: what runs on recordings and logs beside the monitor, not inside it.

=================== =========================================================================
``batch``           recordings -> what ``clearmon analyze`` computes, one row per window
                    and sensor, with the bearings' health (the monitor's code path)
``audit``           ``clearmon audit``: read a monitor's MCAP logs session by session and
                    recompute every logged record, health answer and evidence snapshot
``audit_session``   the audit's recomputation: a session's frames through the monitor's
                    window grid and analyzers, matched with the logged records
``audit_compare``   a logged record or evidence snapshot against its recomputation
``audit_report``    what an audit found (:class:`~service.offline.audit_report.AuditReport`)
``replay``          ``clearmon replay``: republish a log's raw frames on Zenoh
``publishing``      paced frame publishing shared by ``replay`` and the simulator's
                    publisher: the :class:`~service.offline.publishing.Pacer`, the statistics,
                    waiting for subscribers, and the drain that waits until the monitors
                    have received every frame sent
=================== =========================================================================

The monitor's in-memory trend store (:mod:`service.history`) is not here: the monitor serves
it live. ``publishing`` is the one module of this package the simulator may import (the
README's architecture table).
"""
