"""The viewer's token gate (:class:`twin.viewer.access.Gatekeeper`), without a browser: the
wait after wrong tokens holds for the viewer, so a script that reconnects (a new client id
each time) is held back as a browser that stays is (the real-browser tests are in
tests/browser/test_viewer_access.py)."""

from __future__ import annotations

from types import SimpleNamespace

from twin.viewer.access import Gatekeeper


class Client:
    def __init__(self, client_id: int) -> None:
        self.client_id = client_id
        self.notes: list[str] = []

    def add_notification(self, title: str, body: str, **_: object) -> None:
        self.notes.append(title)


class Handle:
    def remove(self) -> None:
        pass


def test_wrong_tokens_hold_back_every_new_connection_too(monkeypatch):
    from twin.viewer import access

    monkeypatch.setattr(access, "time", SimpleNamespace(monotonic=lambda: 100.0))  # no time passes
    unlocked: list[int] = []
    gate = Gatekeeper(SimpleNamespace(), frozenset(), token="right-token",
                      on_unlock=lambda client: unlocked.append(client.client_id))
    first = Client(1)
    gate._check(first, "wrong-token", (Handle(),))
    assert first.notes == ["wrong token"]
    again = Client(2)  # the same script, reconnected: a new client id
    gate._check(again, "right-token", (Handle(),))
    assert again.notes == ["wait"] and unlocked == []
    gate.on_disconnect(again)  # leaving does not clear the count either
    third = Client(3)
    gate._check(third, "right-token", (Handle(),))
    assert third.notes == ["wait"] and unlocked == []
    monkeypatch.setattr(access, "time", SimpleNamespace(monotonic=lambda: 101.5))  # past the 1 s wait
    gate._check(third, "right-token", (Handle(),))
    assert unlocked == [3]
