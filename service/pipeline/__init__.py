"""One path from a window of samples to indicator records with health, shared by the monitor,
``clearmon analyze`` (:mod:`service.offline.batch`), ``clearmon audit`` and ``clearmon evaluate``.

- :mod:`~service.pipeline.sizes`: :func:`~service.pipeline.sizes.window_sizes`, the window
  grid in samples of a sample rate (pure: no analyzer is built to learn it), and
  :data:`~service.pipeline.sizes.MIN_WINDOW_SAMPLES`.
- :mod:`~service.pipeline.analyzers`: :class:`~service.pipeline.analyzers.AnalyzerCache`, the
  bounded cache of :class:`service.analysis.WindowAnalyzer` per sensor and sample rate with
  their shared bearing plans, and :func:`~service.pipeline.analyzers.sensor_stream`, a
  sensor's :class:`service.windows.SensorStream` on that grid.
- :mod:`~service.pipeline.join`: the one multi-sensor join,
  :class:`~service.pipeline.join.WindowJoin` (the windows of the sensors that watch a bearing,
  in a stream or over a record), and
  :func:`~service.pipeline.join.logged_groups`, which reads the join's groups back from logged
  records (as the monitor wrote them, so a replay gives the logged health bit for bit).
- :mod:`~service.pipeline.records`: :class:`~service.pipeline.records.RecordPipeline`, the
  step itself: a sensor's complete window in (its indicators from the analyzer cache, the
  health resets, the sensor-fault check, one record per bearing), the join, the health update
  (:class:`service.health.MachineHealth`), the records with their health out. The monitor's
  core, ``analyze`` (which joins a record's present sensors and gives the run time as the
  health time), the audit (indicators only) and, through ``analyze``, the evaluation use it.

The package ``__init__`` imports nothing, so :mod:`service.analysis` and
:mod:`service.health` can use its pure rooms (``sizes``, ``join``) without an import cycle;
``records`` builds on both.
"""
