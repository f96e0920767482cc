"""The tables, one home for their names and columns, and the SQL both dialects share.

Tables (all times are window starts in ns since the epoch, ``BIGINT``):

``records``
    One row per indicator record; primary key (machine, bearing, sensor, window_start_ns).
``health``
    One row per bearing and window (every sensor's record of a window carries the same
    health: the first one stored is kept); the series columns and the full health as JSON.
``rollups``
    Per (machine, bearing, sensor, resolution, bucket): count, sum, min and max of every
    indicator (``<name>_n``, ``_sum``, ``_min``, ``_max``), added to as records arrive.
``health_rollups``
    The same for the health series, per (machine, bearing, resolution, bucket).
``state_changes``
    Per bearing, the windows whose state differs from the previous window's.
``latest``
    The latest window start per (machine, bearing, sensor).
``meta``
    ``schema_version`` and ``resolutions_s`` (fixed when the database is created).
"""

from __future__ import annotations

from schemas.records import HEALTH_SERIES, INDICATOR_NAMES

SCHEMA_VERSION = "2"

#: What each older schema version lacks: ``{version: (next version, ((table, column
#: definition), ...))}``. Opening an older database adds the columns in one transaction (rows
#: stored before have NULL values and rollup counts of 0) and records the next version, until
#: :data:`SCHEMA_VERSION`. Version 2 added the ``hf_energy`` indicator.
MIGRATIONS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "1": (
        "2",
        (
            ("records", "hf_energy DOUBLE PRECISION"),
            ("rollups", "hf_energy_n BIGINT NOT NULL DEFAULT 0"),
            ("rollups", "hf_energy_sum DOUBLE PRECISION"),
            ("rollups", "hf_energy_min DOUBLE PRECISION"),
            ("rollups", "hf_energy_max DOUBLE PRECISION"),
        ),
    ),
}


def migration_statements(version: str) -> tuple[str, list[str]]:
    """The version after ``version`` and the ``ALTER TABLE`` statements that reach it.

    Raises
    ------
    KeyError
        If no migration starts at ``version``.
    """
    new, columns = MIGRATIONS[version]
    return new, [f"ALTER TABLE {table} ADD COLUMN {col}" for table, col in columns]


#: Columns of ``records``, in order (the staging table ``incoming`` has the same).
RECORD_COLUMNS: tuple[str, ...] = (
    "machine",
    "bearing",
    "sensor",
    "window_start_ns",
    "window_s",
    "rpm",
    "first_seq",
    "last_seq",
    "monitor",
    "version",
    *INDICATOR_NAMES,
)
RECORD_KEY: tuple[str, ...] = ("machine", "bearing", "sensor", "window_start_ns")
#: Columns of ``health`` (and its staging table ``incoming_health``).
HEALTH_COLUMNS: tuple[str, ...] = (
    "machine",
    "bearing",
    "window_start_ns",
    "state",
    *HEALTH_SERIES,
    "detail",
)
HEALTH_KEY: tuple[str, ...] = ("machine", "bearing", "window_start_ns")
#: The four statistics of a rollup column, in the order of their columns.
STATS: tuple[str, ...] = ("n", "sum", "min", "max")

_TYPES = {
    "machine": "TEXT NOT NULL",
    "bearing": "TEXT NOT NULL",
    "sensor": "TEXT NOT NULL",
    "window_start_ns": "BIGINT NOT NULL",
    "window_s": "DOUBLE PRECISION NOT NULL",
    "rpm": "DOUBLE PRECISION",
    "first_seq": "BIGINT NOT NULL",
    "last_seq": "BIGINT NOT NULL",
    "monitor": "TEXT NOT NULL",
    "version": "INTEGER NOT NULL",
    "state": "TEXT NOT NULL",
    "detail": "TEXT NOT NULL",
}


def _type(col: str) -> str:
    return _TYPES.get(col, "DOUBLE PRECISION")


def _stat_columns(names: tuple[str, ...]) -> list[str]:
    out = []
    for name in names:
        out.append(f"{name}_n BIGINT NOT NULL")
        out += [f"{name}_{s} DOUBLE PRECISION" for s in STATS[1:]]
    return out


def create_statements(table_suffix: str = "") -> list[str]:
    """``CREATE TABLE IF NOT EXISTS`` statements of every table.

    Parameters
    ----------
    table_suffix : str
        Appended to tables with a primary key (SQLite: ``WITHOUT ROWID``, rows stored in
        key order).
    """
    sfx = f" {table_suffix}" if table_suffix else ""

    def table(name: str, cols: list[str], key: tuple[str, ...]) -> str:
        body = ", ".join([*cols, f"PRIMARY KEY ({', '.join(key)})"])
        return f"CREATE TABLE IF NOT EXISTS {name} ({body}){sfx}"

    rollup_key = ("machine", "bearing", "sensor", "resolution_s", "bucket_ns")
    head = ["machine TEXT NOT NULL", "bearing TEXT NOT NULL"]
    bucket = ["resolution_s BIGINT NOT NULL", "bucket_ns BIGINT NOT NULL"]
    return [
        "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        table("records", [f"{c} {_type(c)}" for c in RECORD_COLUMNS], RECORD_KEY),
        table("health", [f"{c} {_type(c)}" for c in HEALTH_COLUMNS], HEALTH_KEY),
        table(
            "rollups",
            [*head, "sensor TEXT NOT NULL", *bucket, *_stat_columns(INDICATOR_NAMES)],
            rollup_key,
        ),
        table(
            "health_rollups",
            [*head, *bucket, *_stat_columns(HEALTH_SERIES)],
            ("machine", "bearing", "resolution_s", "bucket_ns"),
        ),
        table(
            "state_changes",
            [*head, "window_start_ns BIGINT NOT NULL", "from_state TEXT", "to_state TEXT NOT NULL"],
            HEALTH_KEY,
        ),
        table(
            "latest",
            [*head, "sensor TEXT NOT NULL", "window_start_ns BIGINT NOT NULL"],
            ("machine", "bearing", "sensor"),
        ),
    ]


def staging_statements() -> list[str]:
    """The connection's temporary staging tables (no key: a batch is deduplicated first)."""
    rec = ", ".join(f"{c} {_type(c)}" for c in RECORD_COLUMNS)
    hea = ", ".join(f"{c} {_type(c)}" for c in HEALTH_COLUMNS)
    return [
        f"CREATE TEMP TABLE IF NOT EXISTS incoming ({rec})",
        f"CREATE TEMP TABLE IF NOT EXISTS incoming_health ({hea})",
    ]


def bucket_sql(column: str, resolution_ns: int) -> str:
    """The start of ``column``'s bucket of ``resolution_ns`` (floor, also for negative times:
    ``%`` keeps the dividend's sign in both SQLite and PostgreSQL)."""
    r = int(resolution_ns)
    return f"({column} - ((({column} % {r}) + {r}) % {r}))"


def _pick(stat: str, target: str, new: str) -> str:
    # the smaller / larger of two values that may be NULL (NULL = no value yet); portable,
    # where SQLite's two-argument min() returns NULL on a NULL and PostgreSQL has LEAST
    op = "<" if stat == "min" else ">"
    return f"CASE WHEN {target} IS NULL OR {new} {op} {target} THEN {new} ELSE {target} END"


def rollup_upsert(
    table: str,
    source: str,
    keys: tuple[str, ...],
    names: tuple[str, ...],
    resolution_s: int,
) -> str:
    """``INSERT ... SELECT ... GROUP BY ... ON CONFLICT DO UPDATE`` adding the rows of
    ``source`` to ``table``'s buckets of ``resolution_s``: counts and sums added, minima and
    maxima kept (so the mean ``sum / n`` stays exact under late and out-of-order records)."""
    bucket = bucket_sql("window_start_ns", resolution_s * 10**9)
    stats = []
    for n in names:
        stats += [f"COUNT({n})", f"SUM({n})", f"MIN({n})", f"MAX({n})"]
    cols = [f"{n}_{s}" for n in names for s in STATS]
    sets = []
    for n in names:
        sets.append(f"{n}_n = {table}.{n}_n + excluded.{n}_n")
        sets.append(
            f"{n}_sum = CASE WHEN {table}.{n}_sum IS NULL THEN excluded.{n}_sum "
            f"WHEN excluded.{n}_sum IS NULL THEN {table}.{n}_sum "
            f"ELSE {table}.{n}_sum + excluded.{n}_sum END"
        )
        for s in ("min", "max"):
            sets.append(f"{n}_{s} = {_pick(s, f'{table}.{n}_{s}', f'excluded.{n}_{s}')}")
    key_list = ", ".join(keys)
    conflict = ", ".join([*keys, "resolution_s", "bucket_ns"])
    return (
        f"INSERT INTO {table} ({key_list}, resolution_s, bucket_ns, {', '.join(cols)}) "
        f"SELECT {key_list}, {int(resolution_s)}, b, {', '.join(stats)} "
        f"FROM (SELECT *, {bucket} AS b FROM {source}) AS s WHERE TRUE "
        f"GROUP BY {key_list}, b "
        f"ON CONFLICT ({conflict}) DO UPDATE SET {', '.join(sets)}"
    )
