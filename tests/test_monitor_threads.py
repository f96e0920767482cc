"""The monitor's state shared between the Zenoh callback thread and the worker."""

from __future__ import annotations

import logging
import threading
import time

from _fixtures import MACHINE
from _util import free_port

from service.monitor import Monitor
from service.zenoh_io import loopback_options


class _SlowSet(set):
    """A set whose membership test gives the other thread its turn before answering, so that
    an unlocked check-then-add interleaves every time instead of once in a while."""

    def __contains__(self, item: object) -> bool:
        found = super().__contains__(item)
        time.sleep(0.001)
        return found


def _warnings(caplog, reason: str) -> int:
    return sum(reason in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)


def test_a_problem_is_logged_once_per_interval_from_two_threads(caplog):
    mon = Monitor(MACHINE, loopback_options(free_port(), serve=True))  # never started
    mon._logged = _SlowSet()
    start = threading.Barrier(2)

    def hammer(thread: str) -> None:
        start.wait()
        for i in range(50):
            mon._problem("queue_full", f"{thread} frame {i}")

    with caplog.at_level(logging.WARNING, logger="service.monitor"):
        threads = [threading.Thread(target=hammer, args=(n,)) for n in ("callback", "worker")]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert _warnings(caplog, "queue_full") == 1
        mon._periodic()  # the next interval logs it again, once
        again = [threading.Thread(target=hammer, args=(n,)) for n in ("callback", "worker")]
        for t in again:
            t.start()
        for t in again:
            t.join()
        assert _warnings(caplog, "queue_full") == 2
