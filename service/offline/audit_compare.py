"""How an audit compares: a logged indicator record or evidence snapshot with its recomputation.

An indicator matches when ``|a - b| <= tolerance * max(|a|, |b|)`` (both NaN also match);
``rpm`` and ``window_s`` likewise, ``first_seq`` and ``last_seq`` exactly. Bit-for-bit equality
is counted apart (:class:`~service.offline.audit_report.IndicatorStat`). Evidence snapshots:
see :func:`compare_evidence`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from schemas.evidence import EvidenceRecord
from schemas.records import INDICATOR_NAMES, IndicatorRecord
from service.offline.audit_report import MAX_REPORTED, AuditReport, Mismatch


def _rel(a: float | None, b: float | None) -> float:
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if a == b:
        return 0.0
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 and math.isfinite(scale) else math.inf


def _same_bits(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return a == b or (math.isnan(a) and math.isnan(b))


@dataclass
class Recomputed:
    """One window recomputed from the logged frames: what its logged records are compared to.

    ``window_s`` in s, ``rpm`` in rpm, ``start_ns`` in ns since the epoch; ``bearings`` maps
    each bearing to its indicator values.
    """

    machine: str
    sensor: str
    start_ns: int
    window_s: float
    rpm: float
    first_seq: int
    last_seq: int
    bearings: dict[str, Any]


def compare_record(rep: AuditReport, rec: IndicatorRecord, rc: Recomputed) -> None:
    """Compare a logged record with its recomputed window and count the outcome in ``rep``.

    Parameters
    ----------
    rep : AuditReport
        Updated in place (counts, per-indicator statistics, the first mismatches); its
        ``tolerance`` is the relative tolerance used.
    rec : IndicatorRecord
        The logged record.
    rc : Recomputed
        The same window, recomputed.
    """
    rep.records_compared += 1
    new = rc.bearings[rec.bearing]
    bad: list[Mismatch] = []
    exact = True

    def check(name: str, a: Any, b: Any, rel: float, same: bool, tol: float) -> None:
        nonlocal exact
        exact = exact and same
        if rel > tol:
            bad.append(
                Mismatch(rec.machine, rec.sensor, rec.bearing, rec.window_start_ns, name, a, b, rel)
            )

    for name in INDICATOR_NAMES:
        a, b = getattr(rec.indicators, name), getattr(new, name)
        if a is None:
            continue  # not logged (velocity RMS before it existed): nothing to compare
        rel = _rel(a, b)
        st = rep.indicators[name]
        st.compared += 1
        same = _same_bits(a, b)
        st.exact += same
        if math.isfinite(rel):
            st.max_rel = max(st.max_rel, rel)
        else:
            st.max_rel = math.inf
        check(name, a, b, rel, same, rep.tolerance)
    check(
        "rpm",
        rec.rpm,
        rc.rpm,
        _rel(rec.rpm, rc.rpm),
        _same_bits(rec.rpm, rc.rpm),
        rep.tolerance,
    )
    check(
        "window_s",
        rec.window_s,
        rc.window_s,
        _rel(rec.window_s, rc.window_s),
        rec.window_s == rc.window_s,
        rep.tolerance,
    )
    for name in ("first_seq", "last_seq"):
        a, b = getattr(rec, name), getattr(rc, name)
        check(name, a, b, 0.0 if a == b else math.inf, a == b, 0.0)
    rep.records_exact += exact
    if bad:
        rep.mismatches += 1
        room = MAX_REPORTED - len(rep.examples)
        rep.examples.extend(bad[: max(room, 0)])


def compare_evidence(
    logged: EvidenceRecord, new: EvidenceRecord, tolerance: float
) -> tuple[list[str], bool]:
    """What differs between a logged and a recomputed snapshot, and whether they are equal
    bit for bit.

    Exact: the window's provenance, rpm, every scalar, the markers, the sideband pairs and the
    diagnosis (as JSON). Spectra: float32 bit for bit, or within ``tolerance`` of the
    spectrum's largest value (reported with the largest difference when beyond it).
    """
    bad: list[str] = []
    exact = True
    a, b = logged.model_dump(mode="json"), new.model_dump(mode="json")
    ea, eb = a.pop("evidence"), b.pop("evidence")
    for k in a:
        if a[k] != b[k]:
            bad.append(f"{k} logged {a[k]!r} recomputed {b[k]!r}")
    for name in ("spectrum", "envelope_spectrum"):
        sa, sb = ea.pop(name), eb.pop(name)
        va = np.asarray(sa.pop("values"), dtype=np.float32)
        vb = np.asarray(sb.pop("values"), dtype=np.float32)
        if sa != sb or va.shape != vb.shape:
            bad.append(f"{name} logged {sa} ({va.size} bins) recomputed {sb} ({vb.size} bins)")
            continue
        if np.array_equal(va.view(np.uint32), vb.view(np.uint32)):
            continue
        exact = False
        scale = float(np.max(np.abs(va))) or 1.0
        diff = float(np.max(np.abs(va.astype(np.float64) - vb))) / scale
        if diff > tolerance:
            bad.append(f"{name} values differ by up to {diff:.3g} of its largest value")
    for k in ea:
        if ea[k] != eb[k]:
            bad.append(
                f"evidence.{k} differs: logged {str(ea[k])[:200]} recomputed {str(eb[k])[:200]}"
            )
    return bad, exact and not bad
