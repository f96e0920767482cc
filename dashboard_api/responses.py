"""What every route shares to answer: JSON writing without a second validation, request
bodies read after authentication, times as the API writes them, the error body and the
OpenAPI examples of a model."""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any, TypeVar

import numpy as np
from fastapi import Response
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic_core import to_json

M = TypeVar("M", bound=BaseModel)


def finite(x: float | None) -> float | None:
    """``float(x)`` if finite, else None (JSON has no NaN or infinity)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)
_MAX_US = (datetime(9999, 12, 31, tzinfo=UTC) - _EPOCH) // timedelta(microseconds=1)


def ns_to_datetime(t_ns: int) -> datetime:
    """Nanoseconds since the epoch to an aware UTC datetime (microsecond resolution).

    Times outside 1970-9999 (a misbehaving sender) are clamped to that range.
    """
    us = min(max(int(t_ns) // 1000, 0), _MAX_US)
    return _EPOCH + timedelta(microseconds=us)


def iso_times(t_ns: Sequence[int]) -> list[str]:
    """Times (ns since the epoch) as the API writes :func:`ns_to_datetime` in JSON: ISO 8601
    with ``Z``, microseconds only when not zero (what pydantic writes for ``datetime``
    fields), clamped the same way. Vectorised: a trend page holds thousands of times."""
    if len(t_ns) == 0:
        return []
    try:
        us = np.clip(np.fromiter(t_ns, dtype=np.int64, count=len(t_ns)) // 1000, 0, _MAX_US)
    except OverflowError:  # beyond int64 (a misbehaving sender): clamp one by one
        us = np.array([min(max(int(t) // 1000, 0), _MAX_US) for t in t_ns], dtype=np.int64)
    t = us.astype("datetime64[us]")
    out = np.datetime_as_string(t, unit="s", timezone="UTC")
    frac = us % 1_000_000 != 0
    if not frac.any():
        return out.tolist()
    obj = out.astype(object)
    obj[frac] = np.datetime_as_string(t[frac], unit="us", timezone="UTC")
    return obj.tolist()


def json_response(content: BaseModel | Any, status_code: int = 200) -> Response:
    """A model instance (or plain JSON-able data) as a JSON response written by pydantic in one
    pass, as FastAPI writes a ``response_model``, but without validating it a second time.

    Routes that build their answer from already validated data return this; their
    ``response_model`` still documents the shape in the OpenAPI document.
    """
    body = content.model_dump_json() if isinstance(content, BaseModel) else to_json(content)
    return Response(body, status_code=status_code, media_type="application/json")


def parse_body(raw: bytes, model: type[M]) -> M:
    """The JSON request body ``raw`` validated as ``model``.

    For routes that read their body themselves, after authentication (a body declared as a
    route parameter is read and parsed before any dependency runs).

    Raises
    ------
    fastapi.exceptions.RequestValidationError
        If the body is not JSON or breaks the model's rules (422, FastAPI's error list).
    """
    try:
        return model.model_validate_json(raw or b"null")
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        for err in errors:
            err["loc"] = ("body", *err.get("loc", ()))
            err.pop("ctx", None)  # may hold exception objects
        raise RequestValidationError(errors) from None


def body_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The ``openapi_extra`` documenting a JSON body read by :func:`parse_body`: a reference
    to the model's schema, which :func:`dashboard_api.app.create_app` adds to the document's
    components for every model of :data:`READ_BODIES`."""
    ref = {"$ref": f"#/components/schemas/{model.__name__}"}
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": ref}}}}


def model_examples(*examples: dict[str, Any]) -> ConfigDict:
    """A model's ``model_config`` showing ``examples`` in the OpenAPI document."""
    return ConfigDict(json_schema_extra={"examples": list(examples)})


class ErrorOut(BaseModel):
    """Body of every 4xx/5xx answer the API itself produces."""

    model_config = model_examples({"detail": "unknown machine 'nope'"})
    detail: str


def error_responses(
    described: dict[int, str], plain: dict[int, str] | None = None
) -> dict[int | str, dict[str, Any]]:
    """A route's ``responses`` for the OpenAPI document: each status of ``described`` with its
    description and an :class:`ErrorOut` body, each of ``plain`` (FastAPI's own answers, such
    as its 422 list) with its description only."""
    out: dict[int | str, dict[str, Any]] = {
        code: {"model": ErrorOut, "description": text} for code, text in described.items()
    }
    out.update({code: {"description": text} for code, text in (plain or {}).items()})
    return out
