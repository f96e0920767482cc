"""The indicator channel's codec: :class:`~schemas.records.IndicatorRecord` as JSON.

Every indicator is a JSON number (plottable in Foxglove as
``/B1/indicators.indicators.msb_se``); the schema is the record's JSON Schema with every
``$ref`` inlined, so that a viewer needs nothing else.
"""

from __future__ import annotations

import json
from typing import Any

from schemas.records import IndicatorRecord


def inline_refs(node: Any, defs: dict[str, Any]) -> Any:
    """``node`` with every ``#/$defs/`` reference replaced by its definition (no ``$defs``)."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            target = dict(defs[ref.removeprefix("#/$defs/")])
            target.update({k: v for k, v in node.items() if k != "$ref"})
            return inline_refs(target, defs)
        return {k: inline_refs(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [inline_refs(v, defs) for v in node]
    return node


def record_json_schema() -> bytes:
    """The JSON Schema of indicator records, with every ``$ref`` inlined.

    Returns
    -------
    bytes
        UTF-8 JSON (schema encoding ``jsonschema``): what Foxglove reads to plot the indicators.
    """
    schema = IndicatorRecord.model_json_schema()
    inlined = inline_refs(schema, schema.get("$defs", {}))
    return json.dumps(inlined, sort_keys=True).encode()


def encode_record_message(rec: IndicatorRecord) -> bytes:
    """An indicator record as its message data (UTF-8 JSON)."""
    return rec.model_dump_json().encode()


def decode_record_message(data: bytes) -> IndicatorRecord:
    """Decode an indicator record message (:func:`encode_record_message`).

    Parameters
    ----------
    data : bytes
        The MCAP message data.

    Returns
    -------
    IndicatorRecord

    Raises
    ------
    pydantic.ValidationError
        If the message is not a valid record (a ``ValueError``).
    """
    return IndicatorRecord.model_validate_json(data)
