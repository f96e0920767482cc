"""The exception tree of ``schemas``: every validation failure names the rule it broke."""

from __future__ import annotations


class SchemaError(ValueError):
    """Base class of every error raised while validating configuration or wire data."""


class ConfigError(SchemaError):
    """A machine configuration file is missing, unreadable or breaks a rule.

    Parameters
    ----------
    source : str
        The file (or preset name) the configuration came from.
    problems : list of (field, rule) pairs
        Each offending field (dotted path) and the rule it breaks.
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = list(problems)
        lines = [f"{source}: {field}: {rule}" for field, rule in self.problems]
        super().__init__("; ".join(lines) if len(lines) < 2 else "\n" + "\n".join(lines))
