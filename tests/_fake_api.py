"""The API in process over the fake monitor of :mod:`conftest_api`, for tests that read its
closed-form series through the routes."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from _util import wait_for
from conftest_api import FakeMonitor, loopback_config
from fastapi.testclient import TestClient

from dashboard_api import build_settings, create_app
from dashboard_api.zenoh_client import MonitorClient


@contextmanager
def fake_api(machine: str) -> Iterator[TestClient]:
    """A test client of the API whose monitor is a :class:`FakeMonitor` of ``machine``."""
    with FakeMonitor(machine) as fake:
        c = MonitorClient.open(loopback_config([], [fake.endpoint]), timeout_s=2.0)
        try:
            assert wait_for(lambda: c.monitor_infos(machine))
            yield TestClient(create_app(build_settings(), c), base_url="http://127.0.0.1")
        finally:
            c.close()
