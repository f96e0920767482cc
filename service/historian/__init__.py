"""The historian: indicator records, health and state changes of many monitors in one
database, with rollups kept up to date as records arrive (``docs/historian.md``).

Pure storage: it imports the schemas and the database drivers (``sqlite3``, ``psycopg``),
never the transport or the MCAP logs (the logs are read by ``clearmon historian import``,
which hands the records to :func:`.backfill.import_records`). Each name is imported from its
module (the package re-exports nothing):

============  ===============================================================================
module        holds
============  ===============================================================================
``model``     the :class:`Historian` protocol and its answers (``Trend``, ``TrendBucket``,
              ``HealthSample``, ``StateChange``, ``BearingKey``), default resolutions, budget
``errors``    ``HistorianError``, ``HistorianConfigError`` (field and rule),
              ``HistorianUnavailable`` (database down, full or locked)
``schema``    the tables and their columns, the bucket expression and the rollup upsert: the
              SQL both dialects share
``dialects``  the small adapter: ``SqliteBackend``, ``PostgresBackend`` (placeholders,
              transactions and locks, bulk loading, TimescaleDB detection)
``sql``       ``SqlHistorian``: the connection and the writes (idempotent batches, pruning,
              state changes); its queries come from ``queries``
``queries``   ``HistorianQueries``, the queries ``SqlHistorian`` derives: trend within a point
              budget, health series, state changes, latest records, records, history columns
``rows``      the row codecs: a record to its rows and back, the records' select, time ranges
``url``       ``open_historian(url)``: ``sqlite:///PATH`` or ``postgresql://...``
``buffered``  ``BufferedHistorianWriter``: a writer's bounded queue and thread; a database
              that is down or full never stops the writer (records lost are counted)
``backfill``  ``import_records``: rebuild or backfill from records read elsewhere (the logs)
============  ===============================================================================
"""
