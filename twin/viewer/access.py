"""Who may drive the twin from a browser: the page's origin, and a token per browser.

Three ways to run a viewer (:class:`twin.viewer.ViewerConfig`):

- open (the one-machine default): every browser that comes from the viewer's own page may
  drive; the controls are shared;
- token: every browser sees the scene, the plots and the status, and gets controls of its
  own once it has entered the token in the panel; the others stay read-only;
- read-only: no controls at all.

In every mode a browser whose page comes from another origin (a web page that opened a
websocket to the viewer, or a DNS-rebinding name) is refused and disconnected: browsers send
the page's ``Origin`` with the websocket's handshake, and the viewer accepts only its own
addresses (``http://127.0.0.1:PORT``, ``http://localhost:PORT``, ``http://[::1]:PORT``, the
address it is bound to) and the origins it is given. A program that is not a browser sends
no origin and is taken as the same machine's (it could claim any origin anyway); the token is
what stops it in the token mode. viser has no public hook on the handshake: the origin is read
from its connection when the browser's first message arrives, before any of its GUI events
can act (viser runs no callback for a browser before then), and a viser that no longer
exposes it refuses every browser (fail closed) with a message naming the cause.
"""

from __future__ import annotations

import hmac
import logging
import math
import time
from collections.abc import Callable, Iterable
from typing import Any

import viser

__all__ = ["MAX_BACKOFF", "Gatekeeper", "allowed_origins"]

log = logging.getLogger(__name__)

MAX_BACKOFF = 30.0
"""The longest wait [s] a browser is made to sit out after wrong tokens (doubling from 1 s)."""


def allowed_origins(host: str, port: int, extra: Iterable[str] = ()) -> frozenset[str]:
    """The page origins a viewer bound to ``host``:``port`` accepts: its loopback names, the
    bound address (unless it is a wildcard) and ``extra`` (lower case, no trailing slash)."""
    names = {"127.0.0.1", "localhost", "[::1]"}
    if host not in ("0.0.0.0", "::", ""):
        names.add(f"[{host}]" if ":" in host else host)
    origins = {f"{scheme}://{name}:{port}" for name in names for scheme in ("http", "https")}
    return frozenset(origins | {o.lower().rstrip("/") for o in extra})


class Gatekeeper:
    """Decides, per browser (viser client id), whether it may drive: :meth:`may_drive`.

    ``token`` None: every browser from an allowed origin may (the open mode); a token: only a
    browser that entered it, through the form :meth:`offer_unlock` adds to its own panel, and
    ``on_unlock(client)`` is then called to give it controls; ``read_only``: none may.
    """

    def __init__(self, server: viser.ViserServer, origins: frozenset[str], token: str | None = None,
                 read_only: bool = False, on_unlock: Callable[[Any], None] = lambda client: None) -> None:
        self.server, self.origins, self.token, self.read_only = server, origins, token, read_only
        self.on_unlock = on_unlock
        self._drivers: set[int] = set()
        self._refused: set[int] = set()
        # wrong tokens in a row and when the last came, for the whole viewer: a browser that
        # reconnects gets a new client id, so a count per client would not hold a script back
        self._failures: tuple[int, float] = (0, -math.inf)
        self._warned = False
        self.refusals = 0  # browsers refused for their origin, since start

    @property
    def mode(self) -> str:
        return "read-only" if self.read_only else ("token" if self.token is not None else "open")

    def may_drive(self, client_id: int) -> bool:
        return client_id in self._drivers

    def refused(self, client_id: int) -> bool:
        """True for a browser refused for its origin."""
        return client_id in self._refused

    async def on_connect(self, client: viser.ClientHandle) -> None:
        """viser's connect callback (run on its event loop before any of the browser's GUI
        events): refuse a foreign page, let an open-mode browser drive, offer the others the form."""
        verdict = self._origin_verdict(client.client_id)  # decided before the first await
        if verdict is not True:
            self._refused.add(client.client_id)
            self.refusals += 1
            log.warning("viewer: browser %s refused: %s", client.client_id, verdict)
            await self._disconnect(client.client_id, verdict)
            return
        if self.mode == "open":
            self._drivers.add(client.client_id)
        elif self.mode == "token":
            self.offer_unlock(client)

    def on_disconnect(self, client: viser.ClientHandle) -> None:
        for group in (self._drivers, self._refused):
            group.discard(client.client_id)

    def _origin_verdict(self, client_id: int) -> bool | str:
        """True when the browser's page may talk to this viewer, else why not."""
        try:
            headers = self.server._websock_server._live_connections[client_id].request.headers
        except (AttributeError, KeyError):
            if not self._warned:
                self._warned = True
                log.error("viewer: this viser does not show a connection's Origin; every browser is refused")
            return "its page's origin cannot be read from this viser (fail closed)"
        origin = headers.get("Origin")
        if origin is None:
            return True  # not a browser: no page of another site behind it
        if origin.lower().rstrip("/") in self.origins:
            return True
        return f"its page comes from {origin}, not from this viewer (pass --viewer-origin to allow one)"

    async def _disconnect(self, client_id: int, reason: str) -> None:
        connection = getattr(getattr(self.server, "_websock_server", None), "_live_connections", {}).get(client_id)
        if connection is not None:
            await connection.close(1008, reason[:120])

    # -- the token ---------------------------------------------------------------------------

    def offer_unlock(self, client: viser.ClientHandle) -> None:
        """A form in ``client``'s own panel: the token, and a button that checks it."""
        gui = client.gui
        note = gui.add_markdown("**Read-only.** Enter the viewer's token to drive the twin from this browser.")
        token = gui.add_text("Token", "", hint="given to whoever may drive (omnitwin serve --viewer-token)")
        unlock = gui.add_button("Unlock controls")
        form = (note, token, unlock)

        def check(event: Any) -> None:
            self._check(client, token.value, form)

        unlock.on_click(check)

    def _check(self, client: Any, typed: str, form: tuple[Any, ...]) -> None:
        cid = client.client_id
        failures, last = self._failures
        wait = min(MAX_BACKOFF, 2.0 ** (failures - 1)) - (time.monotonic() - last) if failures else 0.0
        if wait > 0:
            client.add_notification("wait", f"too many wrong tokens: try again in {math.ceil(wait)} s",
                                    color="red", auto_close_seconds=5.0)
            return
        assert self.token is not None
        if not hmac.compare_digest(typed.encode(), self.token.encode()):
            self._failures = (failures + 1, time.monotonic())
            log.warning("viewer: wrong token from browser %s", cid)
            client.add_notification("wrong token", "the controls stay locked", color="red", auto_close_seconds=5.0)
            return
        self._failures = (0, -math.inf)
        for handle in form:
            handle.remove()
        self._drivers.add(cid)
        self.on_unlock(client)
