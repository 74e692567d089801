"""How episodes are farmed out: one small interface, local processes behind it.

A cluster back end (Ray, say) implements :class:`Executor` and nothing else changes: jobs
are plain dataclasses and results plain dicts.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator


class Executor(ABC):
    @abstractmethod
    def imap_unordered(self, fn: Callable, jobs: Iterable) -> Iterator: ...

    def close(self) -> None:
        pass


class InlineExecutor(Executor):
    """Runs jobs one after another in this process (workers = 1, tests, debugging)."""

    def imap_unordered(self, fn, jobs):
        for job in jobs:
            yield fn(job)


def worker_threads(workers: int) -> int:
    """Torch threads for each of ``workers`` processes: the cores shared out, at least one.
    Threads beyond a process's share wait on each other: with two busy processes on the two
    cores, the grasp network's 16 rotations took 0.66 s on two threads and 0.39 s on one."""
    return max(1, (os.cpu_count() or 1) // workers)


def _init_worker(parent: int, threads: int) -> None:
    """Worker initializer: its share of the cores for torch, and a worker whose parent died
    (killed, not interrupted) exits too, instead of running on and holding a CPU."""
    import torch

    torch.set_num_threads(threads)

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


class ProcessExecutor(Executor):
    """A pool of spawned worker processes; each keeps its own simulator between jobs."""

    def __init__(self, workers: int):
        self.pool = mp.get_context("spawn").Pool(
            workers,
            initializer=_init_worker,
            initargs=(os.getpid(), worker_threads(workers)),
            maxtasksperchild=None,
        )

    def imap_unordered(self, fn, jobs):
        yield from self.pool.imap_unordered(fn, list(jobs), chunksize=1)

    def close(self) -> None:
        self.pool.terminate()
        self.pool.join()


def make_executor(workers: int) -> Executor:
    return InlineExecutor() if workers <= 1 else ProcessExecutor(workers)
