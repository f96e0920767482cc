"""Shared models and wire formats: every process of clearmon speaks these.

This package imports nothing else of the project (a test walks the imports).

==================== ================================================================
``errors``           the exception tree: :class:`SchemaError`, :class:`ConfigError`
``kinematics``       bearing fault orders and mesh frequencies (pure functions)
``machine``          the machine configuration (TOML, pydantic), presets, loading and writing
``machine_parts``    its parts: gear stages, bearings, sensors
``machine_settings`` its sections: ``[indicator]``, ``[health]``, ``[retention]``, ``[physics]``
``presets/``         ``paper-spur``, ``huddersfield-2stage``, ``cwru-de``, ``femto``, ``ims``
``health``           a bearing's health: the rule (levels, baseline, index), the answer
                     after a window with its RUL distribution, what each state means
``records``          indicator records, trend replies and monitor status (JSON)
``evidence``         evidence snapshots: spectra, markers, MSB-SE pairs and diagnosis
``alarms``           alarms, their journal and commands (between a notifier and the API)
``iso10816``         ISO 10816-3 evaluation zones of velocity RMS
``ids``              the id grammar of machines and parts (sensors, bearings, monitors)
``keys``             the Zenoh key expressions
``frames``           the binary accelerometer frame format
``frame_errors``     its error tree: one class and counter key per rule
``dataset``          the manifest of a run-to-failure dataset directory
``version``          clearmon's installed version, as every process reports it
==================== ================================================================
"""

from schemas.errors import ConfigError, SchemaError
from schemas.machine import MachineConfig, load_machine

__all__ = ["ConfigError", "MachineConfig", "SchemaError", "load_machine"]
