"""The notifier's configuration: channels, rules and timings, from a TOML file.

```toml
notifier = "notify-1"            # id on the Zenoh keys (clearmon/@notify/<id>/...)
database = "notify.sqlite"       # the outbox and the alarm journal (relative to this file)
renotify_s = 3600                # remind of an active, unacknowledged alarm (0: never)
stale_s = 30                     # a monitor whose status is older is stale

[webhooks.maintenance]           # JSON POST, signed (HMAC-SHA256)
url = "https://cmms.plant.example/hooks/clearmon"
secret_env = "CLEARMON_HOOK_SECRET"   # or secret = "..." (at least 16 characters)
# timeout_s = 5.0, max_attempts = 8, backoff_s = 1.0, backoff_max_s = 300.0

[apprise]                        # every service Apprise supports, one URL (or list) per name
shift-mail = "mailtos://user:pass@mail.plant.example?to=shift@plant.example"
ops-chat = ["slack://T000/B000/XXXX", "ntfy://ntfy.plant.example/clearmon"]

[[rules]]                        # who hears what; a change goes to every matching rule
machine = "*"                    # glob over machine ids
bearing = "B*"                   # glob over the subject: bearing, sensor or monitor id
kinds = ["health", "sensor", "monitor", "storage"]
min_severity = "warning"         # info, warning, critical
channels = ["maintenance", "shift-mail"]
```

Loading validates everything and raises :class:`schemas.errors.ConfigError` naming the file,
the field and the rule (unknown keys included), like the machine configuration.
"""

from __future__ import annotations

import fnmatch
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from schemas.alarms import SEVERITIES, ChangeKind, severity_rank
from schemas.errors import ConfigError
from schemas.ids import MAX_ID_LENGTH, PART_ID_PATTERN

PartId = Annotated[str, Field(pattern=PART_ID_PATTERN, min_length=1, max_length=MAX_ID_LENGTH)]
#: Shortest webhook secret accepted (characters).
MIN_SECRET_LENGTH = 16
CHANGE_KINDS: tuple[ChangeKind, ...] = ("health", "sensor", "monitor", "storage")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class WebhookConfig(_Strict):
    """A JSON webhook: each delivery is a signed POST of the change (``docs/notify.md``)."""

    url: str = Field(min_length=8, max_length=2000)
    secret: str | None = Field(default=None, min_length=MIN_SECRET_LENGTH, max_length=1000)
    secret_env: str | None = Field(default=None, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    timeout_s: float = Field(default=5.0, gt=0, le=120, description="per attempt (s)")
    max_attempts: int = Field(default=8, ge=1, le=1000, description="before the dead letter")
    backoff_s: float = Field(default=1.0, gt=0, le=3600, description="first retry delay (s)")
    backoff_max_s: float = Field(default=300.0, gt=0, le=86400, description="longest delay (s)")

    @field_validator("url")
    @classmethod
    def _http(cls, v: str) -> str:
        if not v.startswith(("http://", "https://")):
            raise ValueError("must be an http:// or https:// URL")
        return v

    @model_validator(mode="after")
    def _one_secret(self, info: ValidationInfo) -> WebhookConfig:
        if (self.secret is None) == (self.secret_env is None):
            raise ValueError("give exactly one of secret and secret_env")
        if self.secret_env is not None:
            env: Mapping[str, str] = (info.context or {}).get("env", os.environ)
            value = env.get(self.secret_env, "")
            if len(value) < MIN_SECRET_LENGTH:
                raise ValueError(
                    f"secret_env: the environment variable {self.secret_env} must hold a "
                    f"secret of at least {MIN_SECRET_LENGTH} characters"
                    + (" (it is not set)" if self.secret_env not in env else "")
                )
        if self.backoff_max_s < self.backoff_s:
            raise ValueError("backoff_max_s must be >= backoff_s")
        return self


def _apprise_accepts(url: str) -> bool:
    import apprise

    return bool(apprise.Apprise().add(url))


class RuleConfig(_Strict):
    """Which changes go to which channels."""

    machine: str = Field(default="*", min_length=1, max_length=200, description="glob")
    bearing: str = Field(
        default="*", min_length=1, max_length=200, description="glob over bearing/sensor/monitor"
    )
    kinds: list[ChangeKind] = Field(default_factory=lambda: list(CHANGE_KINDS), min_length=1)
    min_severity: Literal["info", "warning", "critical"] = "warning"
    channels: list[PartId] = Field(min_length=1)

    def matches(self, machine: str, subject: str, kind: str, severity: str) -> bool:
        """Whether a change of ``kind`` on ``machine``/``subject`` at ``severity`` matches."""
        return (
            kind in self.kinds
            and severity_rank(severity) >= severity_rank(self.min_severity)
            and fnmatch.fnmatchcase(machine, self.machine)
            and fnmatch.fnmatchcase(subject, self.bearing)
        )


class NotifyConfig(_Strict):
    """The whole notifier configuration (see the module docstring)."""

    notifier: PartId = "notify-1"
    database: str = Field(default="clearmon-notify.sqlite", min_length=1)
    renotify_s: float = Field(default=3600.0, ge=0, le=30 * 86400)
    stale_s: float = Field(default=30.0, gt=0, le=86400)
    webhooks: dict[PartId, WebhookConfig] = Field(default_factory=dict)
    apprise: dict[PartId, str | list[str]] = Field(default_factory=dict)
    rules: list[RuleConfig] = Field(default_factory=list)

    @field_validator("apprise")
    @classmethod
    def _apprise_urls(cls, v: dict[str, str | list[str]]) -> dict[str, str | list[str]]:
        for name, urls in v.items():
            items = [urls] if isinstance(urls, str) else urls
            if not items:
                raise ValueError(f"{name}: give at least one URL")
            for url in items:
                if not _apprise_accepts(url):
                    raise ValueError(
                        f"{name}: {url.split(':', 1)[0]}:// URL not understood by Apprise"
                    )
        return v

    @model_validator(mode="after")
    def _channels_known(self) -> NotifyConfig:
        both = set(self.webhooks) & set(self.apprise)
        if both:
            raise ValueError(f"channel names used twice (webhooks and apprise): {sorted(both)}")
        known = set(self.webhooks) | set(self.apprise)
        for i, rule in enumerate(self.rules):
            unknown = [c for c in rule.channels if c not in known]
            if unknown:
                raise ValueError(f"rules[{i}].channels: unknown channels {unknown}")
        return self

    # ---- derived -------------------------------------------------------------------------
    def channels(self) -> list[str]:
        """Every channel name, webhooks first."""
        return [*self.webhooks, *self.apprise]

    def channels_for(self, machine: str, subject: str, kind: str, severity: str) -> list[str]:
        """The channels of every rule matching a change, each once, in configuration order."""
        out: dict[str, None] = {}
        for rule in self.rules:
            if rule.matches(machine, subject, kind, severity):
                out.update(dict.fromkeys(rule.channels))
        return list(out)

    def secret_of(self, channel: str, env: Mapping[str, str] | None = None) -> bytes:
        """A webhook's secret (from the file or its environment variable)."""
        hook = self.webhooks[channel]
        if hook.secret is not None:
            return hook.secret.encode()
        return (env if env is not None else os.environ)[str(hook.secret_env)].encode()

    def apprise_urls(self, channel: str) -> list[str]:
        """The Apprise URLs of a channel."""
        urls = self.apprise[channel]
        return [urls] if isinstance(urls, str) else list(urls)


def notify_config_from_dict(
    data: dict[str, Any], source: str = "<dict>", env: Mapping[str, str] | None = None
) -> NotifyConfig:
    """Validate a notifier configuration already parsed from TOML.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    source : str
        What the errors name (the file).
    env : mapping, optional
        The environment the ``secret_env`` variables are read from (default ``os.environ``).

    Raises
    ------
    ConfigError
        Naming ``source``, each offending field (dotted path) and the rule it breaks.
    """
    try:
        return NotifyConfig.model_validate(
            data, context={"env": os.environ if env is None else env}
        )
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
            problems.append((loc, err["msg"].removeprefix("Value error, ")))
        raise ConfigError(source, problems) from None


def load_notify_config(path: str | Path, env: Mapping[str, str] | None = None) -> NotifyConfig:
    """Load and validate a notifier configuration file (TOML).

    A relative ``database`` is taken relative to the file's directory.

    Raises
    ------
    ConfigError
        If the file is missing, is not TOML, or breaks a rule.
    """
    p = Path(path)
    source = str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(source, [("(file)", "no such file")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, [("(file)", f"cannot read: {exc}")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, [("(file)", f"not valid TOML: {exc}")]) from None
    cfg = notify_config_from_dict(data, source, env)
    db = Path(cfg.database)
    if not db.is_absolute():
        cfg = cfg.model_copy(update={"database": str(p.resolve().parent / db)})
    return cfg


__all__ = [
    "SEVERITIES",
    "NotifyConfig",
    "RuleConfig",
    "WebhookConfig",
    "load_notify_config",
    "notify_config_from_dict",
]
