"""Exceptions of :mod:`simulator.physics`."""

from __future__ import annotations

__all__ = ["IntegrationError", "InvalidParameterError", "PhysicsError"]


class PhysicsError(Exception):
    """Base class of the errors raised by the physics model."""


class InvalidParameterError(PhysicsError, ValueError):
    """A run input is outside its allowed range; the message names the rule."""

    def __init__(self, name: str, value: object, rule: str) -> None:
        self.name = name
        self.value = value
        self.rule = rule
        super().__init__(f"{name} must be {rule}, got {value!r}")


class IntegrationError(PhysicsError, RuntimeError):
    """The time integration diverged (non-finite state)."""
