"""Module-level task functions for the stage-runner tests (worker processes import them by name)."""
from __future__ import annotations

import os
import signal
import time

from somgen import stages
from somgen.errors import SomgenError


def square(x: int) -> int:
    time.sleep(0.01 * (x % 3))       # finish out of order
    return x * x


def fail_on_odd(x: int) -> int:
    if x % 2:
        raise SomgenError(f"item{x}.h5", "is odd", "give an even one")
    return x


def buggy(x: int) -> int:
    return {}["missing"] if x == 1 else x


def die(x: int) -> int:
    if x == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def counted(x: int) -> int:
    with stages.bar(5, f"inner {x}", "step") as bar:
        for _ in range(5):
            bar.update(1)
    return x


def cv2_threads(_x: int) -> int:
    import cv2

    return cv2.getNumThreads()


def parent_pid(_x: int) -> int:
    return os.getppid()
