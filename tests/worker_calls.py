"""Calls for the worker pool's tests (`test_signals.py`): module-level, so that a spawned worker
imports them by name."""

import os
import signal
import time

from sdfbench.errors import InputError


def double(x):
    return 2 * x


def refuse(x):
    """Bad input met in a worker, as a stability case meets a bad device."""
    raise InputError("case.toml", "device", f"no device {x}")


class TwoPartError(Exception):
    """An exception whose constructor takes two arguments: pickling sends only its message."""

    def __init__(self, a, b):
        super().__init__(f"{a} and {b}")


def raise_two_part(x):
    raise TwoPartError(x, x)


def die(x):
    """A worker killed mid-call (out of memory, a crash in a driver)."""
    os.kill(os.getpid(), signal.SIGKILL)


def sleep(x):
    time.sleep(x)
    return x
