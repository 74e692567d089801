"""Worker processes share the cores out instead of each taking all of them."""

import operator

import torch

from declutter.evaluation.executor import InlineExecutor, ProcessExecutor, worker_threads


def test_worker_threads_shares_the_cores(monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 8)
    assert [worker_threads(w) for w in (1, 2, 3, 8, 16)] == [8, 4, 2, 1, 1]
    monkeypatch.setattr("os.cpu_count", lambda: None)
    assert worker_threads(2) == 1


def test_each_worker_runs_torch_on_its_share():
    ex = ProcessExecutor(2)
    try:
        threads = list(ex.imap_unordered(operator.call, [torch.get_num_threads] * 2))
    finally:
        ex.close()
    assert threads == [worker_threads(2)] * 2


def test_inline_executor_keeps_the_callers_threads():
    before = torch.get_num_threads()
    assert list(InlineExecutor().imap_unordered(operator.call, [torch.get_num_threads])) == [before]
