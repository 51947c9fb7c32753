"""``serve --foxglove-port``: a real websocket client speaking Foxglove's protocol (subprotocol
``foxglove.sdk.v1``, the one foxglove-sdk's server speaks) on a loopback port; messages decoded
with protobuf's decoder from the schema the server advertises."""

from __future__ import annotations

import base64
import itertools
import json
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.sync.client import ClientConnection, connect

from tests.serving import running_server, wait_for
from twin.cli import main
from twin.io.foxglove_live import FoxgloveLive
from twin.io.recording import open_recording
from twin.io.replay import Player
from twin.service import ServerConfig

pytestmark = pytest.mark.timeout(120)

SUBPROTOCOL = "foxglove.sdk.v1"


def _handshake(ws: ClientConnection) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The serverInfo, then the advertised channels by topic (up to /tf's)."""
    info = json.loads(ws.recv(timeout=30))
    channels: dict[str, dict[str, Any]] = {}
    while "/tf" not in channels:
        message = json.loads(ws.recv(timeout=30))
        if message["op"] == "advertise":
            channels.update({c["topic"]: c for c in message["channels"]})
    return info, channels


def _subscribe(ws: ClientConnection, channels: dict[str, dict[str, Any]], topics: dict[int, str]) -> None:
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channels[topic]["id"]}
                                                             for sub, topic in topics.items()]}))


def _data(message: bytes) -> tuple[int, int, bytes]:
    """A messageData frame: (subscription id, log time [ns], payload)."""
    opcode, subscription, log_time = struct.unpack_from("<BIQ", message)
    assert opcode == 0x01
    return subscription, log_time, message[13:]


def test_a_client_gets_server_info_advertise_and_tf_at_the_tick_rate() -> None:
    with running_server(ServerConfig(scenario="table3")) as server:
        with FoxgloveLive(server, port=0) as live:
            with connect(live.url, subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
                assert ws.subprotocol == SUBPROTOCOL
                info, channels = _handshake(ws)
                assert info["op"] == "serverInfo" and info["name"] == "omnitwin"
                tf = channels["/tf"]
                assert (tf["encoding"], tf["schemaName"], tf["schemaEncoding"]) == (
                    "protobuf", "foxglove.FrameTransforms", "protobuf")
                assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
                _subscribe(ws, channels, {1: "/tf", 2: "/robot0/tracking"})
                decode = DecoderFactory().decoder_for("protobuf", Schema(
                    id=1, name=tf["schemaName"], encoding="protobuf", data=base64.b64decode(tf["schema"])))
                tfs, seqs = [], []
                while len(tfs) < 60 or len(seqs) < 60:
                    message = ws.recv(timeout=30)
                    if isinstance(message, str):
                        continue
                    sub, log_time, payload = _data(message)
                    if sub == 1:
                        tfs.append((log_time, decode(payload)))
                    else:
                        seqs.append(json.loads(payload)["seq"])
    base = [m for _, m in tfs]
    assert all(m.transforms[0].child_frame_id == "robot0/odom" for m in base)
    for log_time, m in tfs:
        assert {t.timestamp.seconds * 10**9 + t.timestamp.nanos for t in m.transforms} == {log_time}
    # every tick, in order: the tracking channel's seq counts ticks, one message each
    assert seqs[:60] == list(range(seqs[0], seqs[0] + 60))
    gaps = sorted(b[0] - a[0] for a, b in itertools.pairwise(tfs))
    assert gaps[len(gaps) // 2] == pytest.approx(0.02e9, rel=0.25)  # the median: the 20 ms period


def _client_window(server: Any, live: FoxgloveLive, mode: str, ticks: int = 400) -> tuple[int, int, dict]:
    """Run tests/io/foxglove_client.py in ``mode`` for ``ticks`` ticks of the server: (the loop's
    overruns meanwhile, ticks the encoder published meanwhile, the client's report)."""
    client = subprocess.Popen([sys.executable, "-m", "tests.io.foxglove_client", live.url, mode],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert client.stdout.readline().strip() == "subscribed"
        start, sent = server.latest(), live.sent
        wait_for(lambda: server.latest().seq >= start.seq + ticks, timeout=60, what=f"{ticks} ticks, {mode}")
        end = server.latest()
        # the encoder may be a few snapshots behind the loop: it has caught up, or it dropped some
        wait_for(lambda: live.sent - sent >= end.seq - start.seq or live.dropped, timeout=60,
                 what="the encoder caught up with the loop")
        published = live.sent - sent
        report = json.loads(client.communicate("report\n", timeout=60)[0].strip().splitlines()[-1])
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    return end.overruns - start.overruns, published, report


def test_a_client_that_never_reads_does_not_slow_the_loop() -> None:
    """16 robots (about 1 MB/s of /tf, the meshes every 5 s) to a client process that subscribes
    and then stops reading: the server's socket fills, the sdk drops that client's oldest
    messages, and the path from the loop to the sdk never waits (the encoder publishes every
    tick, none dropped before the sdk). The loop's own overrun counter over windows of 400 ticks
    with that client is compared with as many windows of the same server serving a client that
    reads everything, alternated (read, stall, read, stall): on a shared 2-core machine neither
    is always 0 (other processes take the cores, in bursts), so the stalled windows may not
    overrun more than twice the reading ones, plus 8 (1 % of the ticks)."""
    windows: dict[str, list[tuple[int, int, dict]]] = {"read": [], "stall": []}
    with running_server(ServerConfig(scenario="table3", robots=16, spacing=2.0)) as server:
        with FoxgloveLive(server, port=0, backlog=8) as live:
            for mode in ("read", "stall", "read", "stall"):
                windows[mode].append(_client_window(server, live, mode))
    overruns = {mode: [w[0] for w in ws] for mode, ws in windows.items()}
    print(f"overruns per 400 ticks: {overruns['read']} with a reading client, {overruns['stall']} with a stalled "
          f"one; the encoder published {[w[1] for ws in windows.values() for w in ws]} ticks, dropped "
          f"{live.dropped}; largest /tf gaps at the client "
          f"{[round(w[2]['max_gap'] / 1e6) for ws in windows.values() for w in ws]} ms")
    assert live.dropped == 0 and all(w[1] >= 400 for ws in windows.values() for w in ws)  # nothing waited
    # the reading client kept up (the sdk's backlog of 8 may cost it a burst under load); counted,
    # not timed: a stall of the machine shows as a gap in the ticks' wall times, not as loss
    assert all(w[2]["tf"] >= 0.9 * w[1] for w in windows["read"]), "the reading client got the ticks"
    assert all(w[2]["max_gap"] >= 10 * 0.02e9 for w in windows["stall"]), "the stalled client's oldest were dropped"
    assert sum(overruns["stall"]) <= 2 * sum(overruns["read"]) + 8, f"the loop overran more when stalled: {overruns}"


def test_a_replay_serves_its_ticks_to_foxglove(tmp_path: Path) -> None:
    """``omnitwin replay --foxglove-port``: the player is a twin like the server, so the same
    socket serves the recorded ticks (their recorded values, at the replay's own time)."""
    path = tmp_path / "run.mcap"
    assert main(["simulate", "table2", "--duration", "2", "--record", str(path)]) == 0
    rec = open_recording(path)
    recorded = {r.data["seq"]: r.data for r in rec.records(keys=["omnitwin/robot0/state"])}
    player = Player(rec, speed=1.0, paused=True)
    with FoxgloveLive(player, port=0) as live, connect(live.url, subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
        _, channels = _handshake(ws)
        _subscribe(ws, channels, {1: "/robot0/tracking"})
        player.start()
        player.submit("robot0", "resume")
        rows = []
        while len(rows) < 20:
            message = ws.recv(timeout=30)
            if isinstance(message, bytes):
                rows.append(json.loads(_data(message)[2]))
        player.stop()
    assert [r["seq"] for r in rows] == list(range(rows[0]["seq"], rows[0]["seq"] + 20))
    for row in rows:
        assert [row["e"][k] for k in ("x", "y", "phi")] == recorded[row["seq"]]["e"]
