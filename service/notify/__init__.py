"""Notifications, acknowledgement and the alarm journal (``clearmon notify``).

The notifier subscribes to the monitors' indicator records, statuses and liveliness, turns
state changes into alarms and deliveries, and keeps the alarm journal; ``docs/notify.md``
has the design, the configuration and the measured figures.

============== ==============================================================================
``config``     the TOML configuration (pydantic): channels, rules, timings; errors name the
               file, the field and the rule
``detect``     change detection against each subject's latest state (pure, no IO)
``store``      SQLite: subject states, changes, the transactional outbox (the connection)
``alarm_store`` the alarms side of that database: alarm list, journal, acknowledge, shelve
``channels``   delivery: signed JSON webhooks (httpx) and Apprise URLs; payload and message
``notifier``   the process: Zenoh subscriptions and queryables, worker, dispatcher, senders
============== ==============================================================================

Wire types (changes, alarms, journal, commands) are in :mod:`schemas.alarms`, keys in
:mod:`schemas.keys`.
"""
