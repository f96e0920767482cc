"""The monitoring service: from frames to indicator records with health, and what keeps them.

Pure maths (numpy/scipy only, no IO):

================= ===========================================================================
``dsp/``          signal processing: spectra, envelope, MSB-SE, indicators, trend quality,
                  kurtogram, pre-whitening, fault diagnosis, evidence snapshots
``prognostics/``  baseline, health index, states, onset, RUL (life prior, episode priors,
                  degradation model), detectors, sensor-fault checks
================= ===========================================================================

From a machine to answers:

================= ===========================================================================
``analysis``      machine -> per-sensor plan -> indicator values of one window
``pipeline/``     the one path from a window to records: window sizes, analyzer cache, the
                  multi-sensor join
``reorder``       one sensor's frames back in sequence order (drops, restarts, give-ups)
``windows``       streaming state of one sensor: runs, gaps, the window grid
``health``        machine -> per-bearing health, window by window (analyze, monitor, audit,
                  evaluate share it)
``diagnosis``     machine and recordings -> fault diagnoses per window and bearing
``evidence``      one bearing's window -> the evidence snapshot as logged and served
``history``       the monitor's in-memory trend store
``monitor/``      the monitor: settings, frame queue, counters, core, persistence, evidence
                  worker, the Zenoh node
================= ===========================================================================

Offline:

================= ===========================================================================
``readers/``      recorded files, one module per format (limits checked from headers)
``offline/``      the tools beside the monitor: ``batch`` (what ``clearmon analyze``
                  computes, as rows), ``audit`` (recompute every logged record and evidence
                  snapshot and compare), ``replay`` (republish a log's raw frames), and the
                  paced frame publishing replay shares with the simulator
``evaluation/``   health, alarm leads and RUL scores on runs to failure; Table 11
================= ===========================================================================

Edges (the only modules importing their library) and services beside the monitor:

================= ===========================================================================
``zenoh_io``      the Zenoh edge: configuration and the few verbs the rest uses
``storage/``      the MCAP edge: codecs, logger, retention, recovery, bounded readers
``historian/``    records, health and state changes in SQLite or PostgreSQL, with rollups
``notify/``       the notifier: changes, the outbox, webhooks and Apprise, the alarm journal
``security/``     certificates, identities, access control, Zenoh configs of a plant
================= ===========================================================================

The import rules between these rooms are the README's architecture table
(``tests/test_imports.py``).
"""
