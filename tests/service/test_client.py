"""TwinClient against a real in-process server over Zenoh on loopback."""

from __future__ import annotations

import re
import threading
import time

import pytest

from tests.serving import endpoint, free_port, running_server
from tests.waiting import wait_for
from twin.service.client import StateStream, TwinClient, TwinClientError

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def server():
    with running_server(scenario="table3", robots=2, rate=0.0, paused=True) as s:
        yield s


def test_no_server_is_a_clear_error_within_the_timeout():
    t0 = time.monotonic()
    with pytest.raises(TwinClientError, match="no twin serves robot 'robot0'"):
        TwinClient(connect=endpoint(free_port()), timeout=0.5)
    assert time.monotonic() - t0 < 3.0


def test_a_malformed_endpoint_is_a_client_error():
    with pytest.raises(TwinClientError, match="invalid Zenoh endpoint"):
        TwinClient(connect="tcp/127.0.0.1:notaport")


def test_the_session_is_closed_on_every_exit_path(server):
    with TwinClient(connect=server.config.listen[0]) as client:
        client.subscribe()
        client.subscribe(lambda s: None)
    assert client.session.is_closed()
    with pytest.raises(ZeroDivisionError):
        with TwinClient(connect=server.config.listen[0]) as client:
            client.subscribe()
            raise ZeroDivisionError
    assert client.session.is_closed()
    client.close()  # idempotent


def test_refused_commands_raise_with_the_servers_message(server):
    with TwinClient(connect=server.config.listen[0], robot="robot1") as client:
        refusal = "robot1: gains: kp[1]: must be a number in (0, 10000], got -1"
        with pytest.raises(TwinClientError, match=re.escape(refusal)):
            client.gains(kp=[1, -1, 1])
        with pytest.raises(TwinClientError, match=r"name: must be one of .*, got 'loop'"):
            client.trajectory("loop")
        reply = client.request("gains", {"kp": 0})
        assert reply["ok"] is False and "must be a number in (0, 10000]" in reply["error"]
        assert client.gains(kp=3)["gains"]["kp"] == [3.0, 3.0, 3.0]
        assert client.info()["gains"]["kp"] == [3.0, 3.0, 3.0]


def test_subscriptions_by_callback_and_by_stream(server):
    with TwinClient(connect=server.config.listen[0]) as client:
        got: list = []
        lock = threading.Lock()

        def on_state(state):
            with lock:
                got.append(state.robot)

        client.subscribe(on_state, robot="*")
        stream = client.subscribe(robot="robot1")
        assert isinstance(stream, StateStream)
        assert stream.get(timeout=30).robot == "robot1"
        wait_for(lambda: {"robot0", "robot1"} <= set(got), what="both robots")
        stream.close()
        with pytest.raises(TwinClientError, match="closed"):
            stream.get(timeout=1)
    empty = StateStream(4)
    with pytest.raises(TwinClientError, match=r"no state received within 0\.05 s"):
        empty.get(timeout=0.05)


def test_closing_a_stream_ends_it_at_once():
    """Buffered states are dropped, a get waiting is woken with the error, iteration stops, and a
    state arriving after the close is not taken."""
    stream = StateStream(4)
    stream._push("a state")
    stream._push("another")
    errors: list[Exception] = []
    waiting = StateStream(4)

    def wait() -> None:
        try:
            waiting.get(timeout=60)
        except TwinClientError as exc:
            errors.append(exc)

    thread = threading.Thread(target=wait)
    thread.start()
    wait_for(lambda: waiting._cond._waiters, what="the get waiting")  # blocked in get, not yet called
    stream.close()
    waiting.close()
    thread.join(30)
    assert not thread.is_alive() and "closed" in str(errors[0])
    with pytest.raises(TwinClientError, match="closed"):
        stream.get(timeout=1)
    stream._push("late")
    assert list(stream) == [] and stream.drain() == []


def test_the_stream_buffer_drops_its_oldest_beyond_maxlen(server):
    with TwinClient(connect=server.config.listen[0]) as client:
        stream = client.subscribe(maxlen=3)
        wait_for(lambda: stream.dropped > 0, what="an overflow of the 3-state buffer")
        assert len(stream.drain()) <= 3


def test_step_waits_for_the_periods_at_the_servers_rate(server):
    with TwinClient(connect=server.config.listen[0]) as client:
        client.rate(10.0)
        try:
            k0 = client.info()["k"]
            t0 = time.monotonic()
            reply = client.step(25)  # 0.5 s simulated at 10x: about 50 ms of wall time
            assert reply["k"] == k0 + 25 and time.monotonic() - t0 >= 0.04
        finally:
            client.rate(0.0)


def test_robots_lists_every_served_robot(server):
    with TwinClient(connect=server.config.listen[0]) as client:
        assert client.robots() == ["robot0", "robot1"]
