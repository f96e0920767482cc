"""``clearmon demo``'s end-of-run summaries, read from the API and the notifier's outbox: the
Table 11 comparison, each bearing's final health, the alarms raised and the webhook deliveries."""

from __future__ import annotations

import json
import sqlite3
import ssl
import time
from pathlib import Path
from typing import Any

from clearmon.demo_watch import get_json

TABLE11 = ("msb_se", "bpfo_envelope", "rms", "kurtosis")


def outbox(database: Path) -> dict[str, int]:
    """Rows of the notifier's outbox per status (``pending``, ``delivered``, ``dead``), read
    from its SQLite file (read-only; empty when it does not exist yet)."""
    if not database.is_file():
        return {}
    try:
        db = sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=5)
        try:
            rows = db.execute("SELECT status, COUNT(*) FROM outbox GROUP BY status").fetchall()
        finally:
            db.close()
    except sqlite3.Error:
        return {}
    return {str(k): int(n) for k, n in rows}


def _cell(v: Any) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def sharing_notes(detail: dict[str, Any]) -> list[str]:
    """Why cells of Table 11 repeat: bearings on one sensor, bearings with the same lines."""
    notes = []
    by_sensor: dict[str, list[str]] = {}
    for b in detail.get("bearings", []):
        for sensor in b.get("sensors", []):
            by_sensor.setdefault(sensor, []).append(b["id"])
    for sensor, ids in sorted(by_sensor.items()):
        if len(ids) > 1:
            notes.append(
                f"rms, kurtosis: broadband values of sensor {sensor}, which watches "
                f"{', '.join(ids)}: the same for each of them (they cannot say which wears)"
            )
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for b in detail.get("bearings", []):
        key = (b.get("shaft", ""), round(float(b["frequencies"]["bpfo_hz"]), 6))
        groups.setdefault(key, []).append(b)
    for (shaft, bpfo), bs in groups.items():
        if len(bs) > 1:
            notes.append(
                f"{' = '.join(b['id'] for b in bs)}: the same shaft ({shaft}) and the same "
                f"geometry (BPFO {bpfo:.2f} Hz): the same lines, so every indicator is equal"
            )
    return notes


def table11(
    base: str,
    machine: str,
    truth: dict[str, list[float]] | None = None,
    ctx: ssl.SSLContext | None = None,
) -> str:
    """The Table 11 comparison from the API, headed and with its legend, as text.

    Three readings of each trend: the paper's (Eq. (30) over 15 block means, the API's
    default), Eq. (30) over every window, and ``|Spearman|`` with time.
    """
    mono = f"{base}/api/machines/{machine}/monotonicity"
    paper = get_json(mono, timeout=30, ctx=ctx)
    every = get_json(f"{mono}?method=sign&instants=0", timeout=30, ctx=ctx)
    rank = get_json(f"{mono}?method=rank&instants=0", timeout=30, ctx=ctx)
    detail = get_json(f"{base}/api/machines/{machine}", timeout=30, ctx=ctx)
    k = paper.get("instants", 15)
    ev = {r["bearing"]: r["cells"] for r in every["rows"]}
    rk = {r["bearing"]: r["cells"] for r in rank["rows"]}
    head = f"{'bearing':8} {'indicator':14} {'paper':>7} {'every':>7} {'rank':>7} {'n':>5}"
    lines = [
        f"Table 11: monotonicity of each indicator's trend (0: none, 1: steady), {machine}",
        f"  paper: Eq. (30) sign monotonicity over {k} instants, each the mean of one of {k} "
        f"equal blocks of windows (multiples of 1/{k - 1})",
        "  every: Eq. (30) over every window; rank: |Spearman correlation| with time",
        "  n: windows behind the value",
        head,
        "-" * len(head),
    ]
    for row in paper["rows"]:
        b = row["bearing"]
        for ind in TABLE11:
            c = row["cells"].get(ind, {})
            lines.append(
                f"{b:8} {ind:14} {_cell(c.get('value')):>7} "
                f"{_cell(ev[b].get(ind, {}).get('value')):>7} "
                f"{_cell(rk[b].get(ind, {}).get('value')):>7} {c.get('n', 0):5d}"
            )
    lines += [f"note: {n}" for n in sharing_notes(detail)]
    return "\n".join(lines)


def _duration(v: Any) -> str:
    """Seconds as hours below two days, else days."""
    if v is None:
        return "n/a"
    return f"{v / 3600.0:.1f} h" if v < 172800 else f"{v / 86400.0:.1f} d"


def health_summary(base: str, machine: str, ctx: ssl.SSLContext | None = None) -> str:
    """Each bearing's health after the last window, from the API, headed, as text."""
    lines = [
        f"Health after the last window, {machine} (index in robust-scale units of the "
        "baseline; RUL (the median, or [health] rul_quantile) and 10-90 % band; source: "
        "prior = life distribution at this "
        "age, model = degradation model after onset)"
    ]
    for b in get_json(f"{base}/api/machines/{machine}", timeout=30, ctx=ctx)["bearings"]:
        h = get_json(
            f"{base}/api/machines/{machine}/bearings/{b['id']}/health", timeout=30, ctx=ctx
        )
        hi = h.get("health_index")
        t = h.get("thresholds") or {}
        lines.append(
            f"{b['id']}: {str(h.get('state')).upper():8} index "
            f"{'n/a' if hi is None else f'{hi:.2f}'} (watch {t.get('watch')}, alarm "
            f"{t.get('alarm')})  age {_duration(h.get('age_s'))}  onset at age "
            f"{_duration(h.get('onset_s'))}  RUL {_duration(h.get('rul_s'))} (10-90 %: "
            f"{_duration(h.get('rul_low_s'))} to {_duration(h.get('rul_high_s'))}, "
            f"{h.get('rul_source') or 'n/a'})"
        )
    return "\n".join(lines)


def _hours(iso: str) -> str:
    return iso.replace("T", " ").replace("Z", " UTC")


def alarm_summary(
    base: str,
    machine: str,
    database: Path,
    url: str | None,
    ctx: ssl.SSLContext | None = None,
    settle_s: float = 1.0,
    timeout_s: float = 10.0,
) -> str:
    """The alarms the demo's notifier raised, and its webhook deliveries, as text.

    Waits until the alarm list and the outbox have not changed for ``settle_s`` and no
    delivery is pending (at most ``timeout_s``): the notifier hears the last records when the
    API does.
    """
    q = f"{base}/api/alarms?machine={machine}&state=all&limit=1000"
    t_end = time.monotonic() + timeout_s
    last: tuple[Any, ...] = ()
    since = time.monotonic()
    while True:
        body = get_json(q, timeout=10, ctx=ctx)
        box = outbox(database)
        key = (json.dumps(body["alarms"], sort_keys=True), tuple(sorted(box.items())))
        now = time.monotonic()
        if key != last:
            last, since = key, now
        elif now - since >= settle_s and not box.get("pending"):
            break
        if now > t_end:
            break
        time.sleep(0.2)
    alarms = sorted(body["alarms"], key=lambda a: (a["time"], a["subject"]))
    states = {
        s: sum(a["state"] == s for a in alarms) for s in ("active", "acknowledged", "cleared")
    }
    lines = [
        f"Alarms of {machine} raised by the notifier ({', '.join(body['notifiers']) or 'none'}):"
        f" {len(alarms)} ({states['active']} active, {states['acknowledged']} acknowledged, "
        f"{states['cleared']} cleared); the dashboard lists them with acknowledgement and "
        "shelving"
    ]
    for a in alarms:
        hi = a.get("health_index")
        lines.append(
            f"  {a['subject']}: raised at the window of {_hours(a['time'])} (index "
            f"{'n/a' if hi is None else f'{hi:.2f}'}, RUL {_duration(a.get('rul_s'))}), "
            f"severity {a['severity']}, {a['state']} (now {a['condition']})"
        )
    if url is not None:
        lines.append(
            f"Webhook {url}: {box.get('delivered', 0)} changes delivered, "
            f"{box.get('pending', 0)} pending, {box.get('dead', 0)} given up"
            + (
                " (the pending ones are dropped with the run's journal)"
                if box.get("pending")
                else ""
            )
        )
    return "\n".join(lines)
