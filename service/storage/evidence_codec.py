"""The evidence channel's codec: :class:`~schemas.evidence.EvidenceRecord` as JSON.

The schema is the record's JSON Schema with every ``$ref`` inlined (as for indicator records),
so that Foxglove reads ``/B1/evidence`` without anything else (e.g. plots
``/B1/evidence.evidence.diagnosis.confidence``, or a spectrum's ``values``).
"""

from __future__ import annotations

import json

from schemas.evidence import EvidenceRecord
from service.storage.layout import MAX_EVIDENCE_MESSAGE_BYTES
from service.storage.record_codec import inline_refs


def evidence_json_schema() -> bytes:
    """The JSON Schema of evidence records, ``$ref`` inlined (schema encoding ``jsonschema``)."""
    schema = EvidenceRecord.model_json_schema()
    return json.dumps(inline_refs(schema, schema.get("$defs", {})), sort_keys=True).encode()


def encode_evidence_message(rec: EvidenceRecord) -> bytes:
    """An evidence record as its message data (UTF-8 JSON)."""
    return rec.model_dump_json().encode()


def decode_evidence_message(data: bytes) -> EvidenceRecord:
    """Decode an evidence message (:func:`encode_evidence_message`).

    Raises
    ------
    ValueError
        If it is longer than ``MAX_EVIDENCE_MESSAGE_BYTES`` or not a valid record
        (``pydantic.ValidationError`` is a ``ValueError``).
    """
    if len(data) > MAX_EVIDENCE_MESSAGE_BYTES:
        raise ValueError(
            f"evidence message of {len(data)} bytes, over {MAX_EVIDENCE_MESSAGE_BYTES} "
            "(MAX_EVIDENCE_MESSAGE_BYTES)"
        )
    return EvidenceRecord.model_validate_json(data)
