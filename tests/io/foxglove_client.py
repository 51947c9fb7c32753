"""A Foxglove websocket client in a process of its own, for tests/io/test_foxglove_live.py:
``python -m tests.io.foxglove_client URL read|stall``.

It subscribes to ``/tf``, ``/scene`` and ``/trails`` and prints ``subscribed`` once the first
message has come; then ``read`` keeps reading, ``stall`` reads nothing (a receive buffer of
4 KiB, the websockets client stopping once one frame waits). On a line on stdin it stops: a
reading client at once, a stalled one after reading what it was left, up to a message of that
moment (5 s at most). Then it prints one JSON line, how many ``/tf`` messages it got and the
largest gap between their log times [ns], and exits.
"""

from __future__ import annotations

import itertools
import json
import socket
import struct
import sys
import threading
import time

from websockets.sync.client import connect


def main(url: str, mode: str) -> None:
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if mode == "stall":
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, int(port)))
    stamps: list[int] = []
    with connect(url, sock=sock, subprotocols=["foxglove.sdk.v1"], open_timeout=30, max_size=None,
                 max_queue=1 if mode == "stall" else 256) as ws:
        channels: dict[str, int] = {}
        while "/tf" not in channels:
            message = json.loads(ws.recv(timeout=30))
            if message["op"] == "advertise":
                channels.update({c["topic"]: c["id"] for c in message["channels"]})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channels["/tf"]},
                                                                 {"id": 2, "channelId": channels["/scene"]},
                                                                 {"id": 3, "channelId": channels["/trails"]}]}))
        done = threading.Event()

        def take(message: str | bytes) -> None:
            if isinstance(message, bytes):
                _, sub, log_time = struct.unpack_from("<BIQ", message)
                if sub == 1:
                    stamps.append(log_time)

        while not isinstance(first := ws.recv(timeout=30), bytes):
            pass
        take(first)
        print("subscribed", flush=True)
        if mode == "read":
            def reader() -> None:
                while not done.is_set():
                    try:
                        take(ws.recv(timeout=0.5))
                    except TimeoutError:
                        continue
            thread = threading.Thread(target=reader, daemon=True)
            thread.start()
            sys.stdin.readline()
            done.set()
            thread.join()
        else:
            sys.stdin.readline()
            now = time.time_ns()
            deadline = time.monotonic() + 5.0
            while (not stamps or stamps[-1] < now) and time.monotonic() < deadline:
                try:
                    take(ws.recv(timeout=2))
                except TimeoutError:
                    break
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    print(json.dumps({"tf": len(stamps), "max_gap": max(gaps, default=0)}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
