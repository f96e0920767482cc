"""The id grammar, in one place: machine ids and part ids.

A machine id (``machine = "..."`` in the TOML, the frame header, the second segment of every
Zenoh key, the API's ``{machine}``) is 1 to 64 of ``[a-z0-9_-]``. A part id (sensors, bearings,
stages, shafts, monitors) is 1 to 64 of ``[A-Za-z0-9_.-]``. Neither can hold ``/``, ``*``,
``$`` or ``@``, so no id can change the meaning of a key expression.

The regular expressions here are anchored with ``^`` and ``$``, the form pydantic and FastAPI
take (``Field(pattern=...)``, whose engine reads ``$`` as the end of the text); Python code
checks with :func:`is_machine_id` and :func:`is_part_id` (a full match: ``re.match`` with ``$``
would accept a trailing newline).

Examples
--------
>>> is_machine_id("demo-rig"), is_machine_id("Demo"), is_part_id("acc1.x")
(True, False, True)
"""

from __future__ import annotations

import re

__all__ = [
    "MACHINE_ID_CHARS",
    "MACHINE_ID_PATTERN",
    "MACHINE_ID_RULE",
    "MAX_ID_LENGTH",
    "PART_ID_CHARS",
    "PART_ID_PATTERN",
    "PART_ID_RULE",
    "is_machine_id",
    "is_part_id",
]

#: Longest id (characters; ids are ASCII, so also bytes in a frame header).
MAX_ID_LENGTH = 64
#: The characters of a machine id and of a part id, as the inside of a regex ``[...]``.
MACHINE_ID_CHARS = "a-z0-9_-"
PART_ID_CHARS = "A-Za-z0-9_.-"
#: The rules as people read them (error messages, docs): ``[a-z0-9_-]{1,64}``.
MACHINE_ID_RULE = f"[{MACHINE_ID_CHARS}]{{1,{MAX_ID_LENGTH}}}"
PART_ID_RULE = f"[{PART_ID_CHARS}]{{1,{MAX_ID_LENGTH}}}"
#: Anchored patterns for ``pattern=`` of pydantic and FastAPI.
MACHINE_ID_PATTERN = f"^{MACHINE_ID_RULE}$"
PART_ID_PATTERN = f"^{PART_ID_RULE}$"

_MACHINE_RE = re.compile(MACHINE_ID_RULE)
_PART_RE = re.compile(PART_ID_RULE)


def is_machine_id(text: str) -> bool:
    """Whether ``text`` is a machine id (1 to 64 of ``[a-z0-9_-]``, nothing else)."""
    return _MACHINE_RE.fullmatch(text) is not None


def is_part_id(text: str) -> bool:
    """Whether ``text`` is a part id (1 to 64 of ``[A-Za-z0-9_.-]``, nothing else)."""
    return _PART_RE.fullmatch(text) is not None
