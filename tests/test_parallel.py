"""The bounded worker pool: a failure never discards results that finished beside it."""

from __future__ import annotations

import concurrent.futures

import pytest

from forcealign import parallel


def _no_state() -> None:
    pass


def _square_or_fail(item: int) -> int:
    if item < 0:
        raise ValueError(f"item {item}")
    return item * item


def test_results_finished_with_a_failure_are_yielded_before_it(monkeypatch):
    # Under load the main process can wake once for a result and a failure together;
    # waiting for every queued item forces that case on each wait.
    def wait_for_all(futures, return_when):
        return concurrent.futures.wait(futures, return_when=concurrent.futures.ALL_COMPLETED)

    monkeypatch.setattr(parallel, "wait", wait_for_all)
    items = [1, 2, 3, -1, 5, 6]
    got = []
    with pytest.raises(ValueError, match="item -1"):
        for result in parallel.imap_unordered(_square_or_fail, items, 2, _no_state):
            got.append(result)
    # The first wait holds 1, 2, 3 and -1 (two queued per worker): all three results come out.
    assert sorted(got) == [1, 4, 9]


def test_every_item_is_yielded_once_without_failures():
    got = list(parallel.imap_unordered(_square_or_fail, range(7), 2, _no_state))
    assert sorted(got) == [i * i for i in range(7)]
