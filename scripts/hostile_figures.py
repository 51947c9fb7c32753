"""Measure what hostile input costs a served twin, on this machine (figures for notes, not a test).

    python scripts/hostile_figures.py [--flood 20000]

Starts ``omnitwin serve`` (one robot, rate 1, T = 20 ms) as its own process on loopback and,
from this process:

- oversize: four concurrent 200 MB command payloads; the server's resident memory before and
  after, and what the queriers got;
- flood: N ``gains`` queries sent as fast as Zenoh takes them, not waiting for replies, from a
  process of their own; the reply latency (p50, p99, max) of those answered, how many were busy
  or unanswered, the largest gap between two state messages this (otherwise idle) process
  received meanwhile, and the overruns and CPU time the server spent over the flood.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.serving import start_process
from twin import protocol
from twin.infra import open_session, query


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        return next(int(line.split()[1]) / 1024 for line in fh if line.startswith("VmRSS:"))


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of process ``pid`` so far [s]."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def send_flood(port: int, n: int) -> dict:
    """Send ``n`` gains queries to the server on ``port`` as fast as Zenoh takes them, then
    collect the replies: what came back and how long each took."""
    with open_session(connect=[f"tcp/127.0.0.1:{port}"], mode="client", wait=10) as session:
        key = protocol.cmd_key("robot0", "gains")
        query(session, protocol.info_key("robot0"), timeout=5)
        sent, handlers = [], []
        start = time.monotonic()
        for _ in range(n):
            sent.append(time.monotonic())
            handlers.append(session.get(key, payload=b'{"kp": 2}', timeout=30))
        sending = time.monotonic() - start
        latencies: list[float] = []
        outcome = {"ok": 0, "busy": 0, "refused": 0, "none": 0}
        for t0, handler in zip(sent, handlers):
            replies = [r for r in handler if r.ok is not None]
            if not replies:
                outcome["none"] += 1
                continue
            latencies.append(time.monotonic() - t0)
            reply = protocol.decode_reply(replies[0].ok.payload.to_bytes())
            outcome["ok" if reply["ok"] else "busy" if reply.get("busy") else "refused"] += 1
        return {"start": start, "end": time.monotonic(), "sending": sending, "outcome": outcome,
                "latencies": latencies}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flood", type=int, default=20_000, help="queries in the flood (default: 20000)")
    parser.add_argument("--size", type=int, default=200, help="MB per oversized payload (default: 200)")
    parser.add_argument("--flooder", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.flooder:
        print(json.dumps(send_flood(args.flooder, args.flood)))
        return 0
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.machine())
    print(f"machine: {cpu}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, Python {platform.python_version()}")
    proc, port = start_process(lambda p: ["serve", "--no-viewer", "--listen", f"tcp/127.0.0.1:{p}"])
    try:
        with open_session(connect=[f"tcp/127.0.0.1:{port}"], mode="client", wait=10) as session:
            key = protocol.cmd_key("robot0", "gains")
            query(session, protocol.info_key("robot0"), timeout=5)
            time.sleep(1.0)  # let the server settle before the memory reading
            before = rss_mb(proc.pid)
            big = b" " * (args.size << 20)
            with concurrent.futures.ThreadPoolExecutor(4) as pool:
                answers = list(pool.map(lambda _: query(session, key, big, timeout=30), range(4)))
            after = rss_mb(proc.pid)
            got = [a[0].error or json.loads(a[0].payload)["error"][:40] if a else "nothing" for a in answers]
            print(f"oversize: 4 x {args.size} MB: server RSS {before:.0f} -> {after:.0f} MB; replies: {got}")

            stamps: list[float] = []
            sub = session.declare_subscriber(protocol.state_key("robot0"), lambda s: stamps.append(time.monotonic()))
            time.sleep(1.0)
            info0 = json.loads(query(session, protocol.info_key("robot0"), timeout=5)[0].payload)
            before, cpu0 = rss_mb(proc.pid), cpu_seconds(proc.pid)
            # The flood comes from a process of its own: this one only watches the state stream,
            # so the gaps it sees are the server's, not a busy querier's.
            flooder = subprocess.run([sys.executable, __file__, "--flooder", str(port), "--flood", str(args.flood)],
                                     capture_output=True, text=True, timeout=300, check=True)
            flood = json.loads(flooder.stdout)
            cpu = cpu_seconds(proc.pid) - cpu0
            time.sleep(1.0)
            sub.undeclare()
            window = [t for t in stamps if flood["start"] - 0.5 <= t <= flood["end"] + 0.5]
            gaps = np.diff(window) if len(window) > 1 else np.array([np.nan])
            info = json.loads(query(session, protocol.info_key("robot0"), timeout=5)[0].payload)
            lat = np.array(flood["latencies"]) * 1e3
            print(f"flood: {args.flood} queries sent in {flood['sending']:.2f} s; {flood['outcome']}; reply latency "
                  f"p50 {np.percentile(lat, 50):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms, max {lat.max():.1f} ms; "
                  f"largest state gap {np.nanmax(gaps) * 1e3:.1f} ms over {len(window)} states "
                  f"({flood['end'] - flood['start']:.2f} s); server overruns {info['overruns'] - info0['overruns']}, "
                  f"CPU {cpu:.2f} s; RSS {before:.0f} -> {rss_mb(proc.pid):.0f} MB")
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
