"""What real TCP makes of delay, jitter and loss on a dense stream, against the link-fault
proxy's model of it (corral/faults/link.py): the one-way latency of 64-byte messages sent
every 5 ms (a control loop's pace, one way, as states and commands flow), per setting.

    python bench/tcp_loss.py [--messages 4000] [--json-only]      (root: namespaces, tun)
    python bench/tcp_loss.py --swarm [SCENARIO] [--delay-ms 25 --jitter-ms 10 --loss 0.01]
                             [--duration 30] [--runs 1]

``--swarm`` flies a realtime ``corral up`` (headless, routed) over the kernel's TCP instead:
its router alone in one namespace, the plant, the agents and the supervisor in the other, so
every message crosses the relay twice (up to the router and down from it) and sees the
setting twice. It prints each run's summary line (spread, time to consensus, violations,
flips, the plant's watchdog ticks, rejected messages).

**Kernel** rows: the sender and receiver sit in two network namespaces made for the run
(and deleted after), joined by two tun devices whose packets this process relays: each
packet waits delay + U(-jitter, +jitter) in order per direction (like the proxy, a link
that keeps order) and is dropped with probability ``loss``, each way, ACKs included.
Both ends are the kernel's own TCP (RACK, tail loss probes, SACK, whatever it runs), so
the rows show what it recovers and how fast. No packet leaves the two namespaces: their
only interfaces are the tun devices and the relay writes each packet to the other one.
**Proxy** rows: the same stream on loopback through :class:`corral.net.link_proxy.ProxyThread`
with the same settings. Both clocks are this machine's monotonic clock (not per namespace).

Prints one JSON line per row, then a table of the latency's p50 / p90 / p99 / max and the
share of messages later than delay + jitter + 20 ms (those behind a loss).
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import random
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import msgspec

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.table import print_table  # noqa: E402
from corral.faults.link import LinkSettings  # noqa: E402
from corral.net.link_proxy import ProxyThread  # noqa: E402

SETTINGS = [(50.0, 0.0, 0.02), (50.0, 20.0, 0.02), (25.0, 0.0, 0.05), (10.0, 0.0, 0.02)]  # delay_ms, jitter_ms, loss
PACE_S = 0.005
SIZE = 64
LATE_MS = 20.0  # a message later than delay + jitter + this waited behind a loss
TUNSETIFF, IFF_TUN, IFF_NO_PI = 0x400454CA, 0x0001, 0x1000
HERE, THERE = "10.213.11.1", "10.213.11.2"
PORT = 7000

RECEIVER = """
import json, socket, struct, sys, time
server = socket.create_server((sys.argv[1], int(sys.argv[2])))
print("ready", flush=True)
conn, _ = server.accept()
n, size, buf, out = int(sys.argv[3]), int(sys.argv[4]), b"", []
while len(out) < n:
    data = conn.recv(65536)
    if not data:
        break
    now, buf = time.monotonic(), buf + data
    while len(buf) >= size:
        out.append(now - struct.unpack_from("<d", buf)[0])
        buf = buf[size:]
print(json.dumps(out), flush=True)
"""

SENDER = """
import socket, struct, sys, threading, time
s = socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=30)
s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
n, size, pace, wait = int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), threading.Event()
for _ in range(n):
    s.sendall(struct.pack("<d", time.monotonic()).ljust(size, b"x"))
    wait.wait(pace)
s.shutdown(socket.SHUT_WR)
s.recv(1)
"""


def stream(n: int, listen: tuple[str, int], target: tuple[str, int], namespaces: tuple = (None, None)) -> list[float]:
    """One-way latencies (s) of ``n`` messages: a receiver listening on ``listen`` (in
    ``namespaces[1]`` if given), a sender connecting to ``target`` (in ``namespaces[0]``)."""

    def argv(ns: str | None, code: str, *rest: object) -> list[str]:
        head = ["ip", "netns", "exec", ns] if ns else []
        return [*head, sys.executable, "-c", code, *map(str, rest)]

    receiver = subprocess.Popen(argv(namespaces[1], RECEIVER, *listen, n, SIZE), stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout is not None and receiver.stdout.readline().strip() == "ready"
        sender = subprocess.Popen(argv(namespaces[0], SENDER, *target, n, SIZE, PACE_S))
        out = json.loads(receiver.stdout.readline())
        sender.wait(60)
        return out
    finally:
        receiver.kill()
        receiver.wait()


class Relay:
    """Two tun devices, one in each of two new namespaces, and the packets between them
    delayed, jittered and dropped per direction (the module docstring)."""

    def __init__(self, tag: str, rng: random.Random) -> None:
        self.tag, self.rng = tag, rng
        self.settings = LinkSettings()
        self.fds: list[int] = []
        self.stop = threading.Event()
        self.namespaces = [f"{tag}a", f"{tag}b"]

    def _tun(self, name: str) -> int:
        fd = os.open("/dev/net/tun", os.O_RDWR)
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
        return fd

    def __enter__(self) -> Relay:
        for ns, (me, peer) in zip(self.namespaces, ((HERE, THERE), (THERE, HERE))):
            dev = f"{ns}t"
            self.fds.append(self._tun(dev))
            for step in (
                ["ip", "netns", "add", ns],
                ["ip", "link", "set", dev, "netns", ns],
                ["ip", "-n", ns, "addr", "add", me, "peer", peer, "dev", dev],
                ["ip", "-n", ns, "link", "set", dev, "up"],
                ["ip", "-n", ns, "link", "set", "lo", "up"],
            ):
                subprocess.run(step, check=True, capture_output=True)
        for src, dst in ((0, 1), (1, 0)):
            line: deque[tuple[float, bytes]] = deque()
            ready = threading.Condition()
            threading.Thread(target=self._read, args=(self.fds[src], line, ready), daemon=True).start()
            threading.Thread(target=self._write, args=(self.fds[dst], line, ready), daemon=True).start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for ns in self.namespaces:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        for fd in self.fds:
            os.close(fd)

    def _read(self, fd: int, line: deque, ready: threading.Condition) -> None:
        last_due = 0.0
        while not self.stop.is_set():
            try:
                packet = os.read(fd, 65536)
            except OSError:
                return
            s = self.settings
            if self.rng.random() < s.loss:
                continue
            wait_s = max(0.0, s.delay_ms + self.rng.uniform(-s.jitter_ms, s.jitter_ms)) / 1e3
            last_due = max(last_due, time.monotonic() + wait_s)
            with ready:
                line.append((last_due, packet))
                ready.notify()

    def _write(self, fd: int, line: deque, ready: threading.Condition) -> None:
        while not self.stop.is_set():
            with ready:
                while not line:
                    ready.wait(0.5)
                    if self.stop.is_set():
                        return
                due, packet = line.popleft()
            delay = due - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
            try:
                os.write(fd, packet)
            except OSError:
                return


def stats(link: str, latencies: list[float], delay_ms: float, jitter_ms: float, loss: float) -> dict:
    r = sorted(x * 1e3 for x in latencies)
    n = len(r)
    return {
        "bench": "tcp_loss",
        "link": link,
        "delay_ms": delay_ms,
        "jitter_ms": jitter_ms,
        "loss": loss,
        "messages": n,
        "p50_ms": r[n // 2],
        "p90_ms": r[int(0.9 * (n - 1))],
        "p99_ms": r[int(0.99 * (n - 1))],
        "max_ms": r[-1],
        "late": sum(x > delay_ms + jitter_ms + LATE_MS for x in r) / n,
    }


def swarm(args: argparse.Namespace) -> int:
    """Realtime ``corral up`` runs with every link through the relay (module docstring)."""
    settings = LinkSettings(delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss)
    corral = [sys.executable, "-m", "corral"]
    endpoint = f"tcp/{THERE}:{PORT}"
    rows = []
    with Relay(f"tl{os.getpid() % 100000}", random.Random(1)) as relay, tempfile.TemporaryDirectory() as tmp:
        relay.settings = settings
        here, there = relay.namespaces
        router = subprocess.Popen(
            ["ip", "netns", "exec", there, *corral, "router", "--listen", endpoint], stdout=subprocess.PIPE, cwd=ROOT
        )
        try:
            assert router.stdout is not None and router.stdout.readline().startswith(b"corral router listening")
            for run in range(args.runs):
                summary = Path(tmp) / f"summary-{run}.json"
                up = [*corral, "up", args.scenario, "--headless", "--clock", "realtime", "--links", "routed"]
                up += ["--router", endpoint, "--duration", str(args.duration), "--summary", str(summary)]
                up += ["--run-dir", str(Path(tmp) / f"run-{run}")]
                done = subprocess.run(["ip", "netns", "exec", here, *up], cwd=ROOT, capture_output=True, text=True)
                s = json.loads(summary.read_text())
                ticks: dict[str, int] = {}
                for uav in s["uav"].values():
                    for step, n in uav.get("watchdog_ticks", {}).items():
                        ticks[step] = ticks.get(step, 0) + n
                row = {
                    "bench": "tcp_loss",
                    "swarm": s["scenario"],
                    "per_crossing": msgspec.to_builtins(settings),
                    "exit": done.returncode,
                    "final_spread_m": s["final_spread_m"],
                    "time_to_consensus_s": s["time_to_consensus_s"],
                    "violations": s["violations"],
                    "flipped": s["flipped"],
                    "watchdog_ticks": ticks,
                    "rejected": s.get("rejected", {}),
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
        finally:
            router.terminate()
            router.wait(10)
    return 0 if all(r["exit"] == 0 for r in rows) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=4000)
    ap.add_argument("--json-only", action="store_true")
    ap.add_argument("--swarm", nargs="?", const="topologies/paper-sim.toml", metavar="SCENARIO", dest="scenario")
    ap.add_argument("--delay-ms", type=float, default=25.0, help="--swarm: each crossing, each way")
    ap.add_argument("--jitter-ms", type=float, default=10.0)
    ap.add_argument("--loss", type=float, default=0.01)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args()
    if args.scenario:
        return swarm(args)
    rows = []
    with Relay(f"tl{os.getpid() % 100000}", random.Random(1)) as relay:
        for delay_ms, jitter_ms, loss in SETTINGS:
            settings = LinkSettings(delay_ms=delay_ms, jitter_ms=jitter_ms, loss=loss)
            relay.settings = settings
            kernel = stream(args.messages, (THERE, PORT), (THERE, PORT), tuple(relay.namespaces))
            rows.append(stats("kernel", kernel, delay_ms, jitter_ms, loss))
            print(json.dumps(rows[-1]), flush=True)
            with socket.create_server(("127.0.0.1", 0)) as probe:
                port = probe.getsockname()[1]  # (free again for the receiver)
            with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", port), settings, seed=1) as proxy:
                modelled = stream(args.messages, ("127.0.0.1", port), ("127.0.0.1", proxy.port))
            rows.append(stats("proxy", modelled, delay_ms, jitter_ms, loss))
            print(json.dumps(rows[-1]), flush=True)
    if not args.json_only:
        print_table(
            f"one-way latency of {SIZE}-byte messages every {PACE_S * 1e3:g} ms, {args.messages} each (ms)",
            rows,
            "link | delay=delay_ms:g | jitter=jitter_ms:g | loss:g | p50=p50_ms:.1f | p90=p90_ms:.1f"
            " | p99=p99_ms:.1f | max=max_ms:.1f | late:.1%",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
