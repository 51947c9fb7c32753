"""The hand-over from the twin's loop to a publisher thread: bounded, oldest dropped and
counted, lossless on request, and a failing item does not stop the flow."""

from __future__ import annotations

import threading

from tests.waiting import wait_for
from twin.infra.backlog import Backlog


def test_a_stuck_consumer_costs_the_oldest_items_counted_and_the_producer_never_waits():
    release, taken = threading.Event(), []

    def consume(item: int) -> None:
        release.wait(10)
        taken.append(item)

    backlog = Backlog(3, consume, "test-backlog").start()
    try:
        backlog.push(0)
        wait_for(lambda: not backlog._items, what="the first item taken by the consumer")
        for item in range(1, 11):  # the consumer is stuck on item 0: these return at once
            backlog.push(item)
        assert backlog.dropped == 7 and list(backlog._items) == [8, 9, 10]
        release.set()
        wait_for(lambda: taken == [0, 8, 9, 10], what="the items left, in order")
    finally:
        release.set()
        backlog.close()


def test_lossless_waits_for_room_and_a_failing_item_is_passed_over():
    taken: list[int] = []

    def consume(item: int) -> None:
        if item == 3:
            raise RuntimeError("a bad item")
        taken.append(item)

    backlog = Backlog(2, consume, "test-lossless", lossless=True).start()
    try:
        for item in range(20):
            backlog.push(item)
        wait_for(lambda: len(taken) == 19, what="every item but the bad one")
        assert taken == [i for i in range(20) if i != 3] and backlog.dropped == 0
    finally:
        backlog.close()
