"""What the link-fault proxy (corral/net/link_proxy.py) does to a round trip, against its setting:
an echo server on loopback, a client sending 64 bytes and waiting for them, one round trip
every 5 ms (a control loop's pace), directly and through a proxy per setting.

    python bench/link_proxy.py [--round-trips 300] [--kernel-loss] [--json-only]

``--kernel-loss`` (root) also measures real packet loss for comparison with the proxy's
model of it: a network namespace and a veth pair made for the run (and deleted after), an
nftables rule dropping 5 % of the packets each way inside it, the same client in the
namespace against the echo server on the veth's other end.

Prints one JSON line per setting, then a table: the round trip's p50 / p90 / p99 and max,
the proxy's own overhead at p50 (round trip p50 - direct p50 - 2 x delay) and the share of
round trips slower than 2 x delay + 100 ms (those that waited for a retransmission).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.table import print_table  # noqa: E402
from corral.faults.link import LinkSettings  # noqa: E402
from corral.net.link_proxy import ProxyThread  # noqa: E402

SETTINGS = [  # delay_ms, jitter_ms, loss
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (10.0, 0.0, 0.0),
    (50.0, 0.0, 0.0),
    (25.0, 5.0, 0.0),
    (0.0, 0.0, 0.05),
    (25.0, 0.0, 0.05),
]
PACE_S = 0.005
PAYLOAD = b"x" * 64
KERNEL_LOSS_PERCENT = 5

CLIENT = """
import json, socket, sys, threading, time
s = socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=30)
s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
pace, out = threading.Event(), []
for _ in range(int(sys.argv[3])):
    t0 = time.monotonic()
    s.sendall(b"x" * 64)
    got = 0
    while got < 64:
        got += len(s.recv(65536))
    out.append(time.monotonic() - t0)
    pace.wait(float(sys.argv[4]))
print(json.dumps(out))
"""


def echo_server(host: str = "127.0.0.1") -> socket.socket:
    """A TCP echo server on ``host`` (its threads are daemons: they end with the bench)."""
    server = socket.create_server((host, 0))

    def echo(conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=echo, args=(conn,), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    return server


def round_trips(port: int, n: int, host: str = "127.0.0.1") -> list[float]:
    pace = threading.Event()
    out = []
    with socket.create_connection((host, port), timeout=30) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for _ in range(n):
            t0 = time.monotonic()
            s.sendall(PAYLOAD)
            got = 0
            while got < len(PAYLOAD):
                got += len(s.recv(65536))
            out.append(time.monotonic() - t0)
            pace.wait(PACE_S)
    return out


def stats(name: str, rtts: list[float], direct_p50_ms: float, delay_ms: float, jitter_ms: float, loss: float) -> dict:
    r = sorted(x * 1e3 for x in rtts)
    n = len(r)
    p50 = r[n // 2]
    return {
        "bench": "link_proxy",
        "link": name,
        "delay_ms": delay_ms,
        "jitter_ms": jitter_ms,
        "loss": loss,
        "round_trips": n,
        "rtt_p50_ms": p50,
        "rtt_p90_ms": r[int(0.9 * (n - 1))],
        "rtt_p99_ms": r[int(0.99 * (n - 1))],
        "rtt_max_ms": r[-1],
        "overhead_p50_ms": p50 - direct_p50_ms - 2 * delay_ms,
        "retransmitted": sum(x > 2 * delay_ms + 100.0 for x in r) / n,
    }


def kernel_loss(n: int) -> list[float]:
    """Round trips over a veth pair into a namespace that drops 5 % of packets each way."""
    tag = f"lpb{os.getpid() % 100000}"
    ns, outside, inside = tag, f"{tag}a", f"{tag}b"
    here, there = "10.213.9.1", "10.213.9.2"
    rule = (
        "table inet lossy {\n"
        f"  chain in {{ type filter hook input priority 0; numgen random mod 100 < {KERNEL_LOSS_PERCENT} drop; }}\n"
        f"  chain out {{ type filter hook output priority 0; numgen random mod 100 < {KERNEL_LOSS_PERCENT} drop; }}\n"
        "}\n"
    )
    steps = [
        ["ip", "netns", "add", ns],
        ["ip", "link", "add", outside, "type", "veth", "peer", "name", inside],
        ["ip", "link", "set", inside, "netns", ns],
        ["ip", "addr", "add", f"{here}/24", "dev", outside],
        ["ip", "link", "set", outside, "up"],
        ["ip", "netns", "exec", ns, "ip", "addr", "add", f"{there}/24", "dev", inside],
        ["ip", "netns", "exec", ns, "ip", "link", "set", inside, "up"],
    ]
    try:
        for step in steps:
            subprocess.run(step, check=True, capture_output=True)
        subprocess.run(["ip", "netns", "exec", ns, "nft", "-f", "-"], input=rule.encode(), check=True)
        server = echo_server(here)
        try:
            port = server.getsockname()[1]
            argv = ["ip", "netns", "exec", ns, sys.executable, "-c", CLIENT, here, str(port), str(n), str(PACE_S)]
            done = subprocess.run(argv, check=True, capture_output=True, text=True, timeout=600)
        finally:
            server.close()
        return json.loads(done.stdout)
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", outside], capture_output=True)  # (gone with the namespace, usually)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--round-trips", type=int, default=300)
    ap.add_argument("--kernel-loss", action="store_true", help="also real 5 %% loss in a namespace (root)")
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    server = echo_server()
    port = server.getsockname()[1]
    rows = []
    direct = stats("direct", round_trips(port, args.round_trips), 0.0, 0.0, 0.0, 0.0)
    direct_p50 = direct["rtt_p50_ms"]
    direct["overhead_p50_ms"] = 0.0
    rows.append(direct)
    print(json.dumps(direct), flush=True)
    for delay_ms, jitter_ms, loss in SETTINGS:
        settings = LinkSettings(delay_ms=delay_ms, jitter_ms=jitter_ms, loss=loss)
        with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", port), settings, seed=1) as proxy:
            rtts = round_trips(proxy.port, args.round_trips)
        row = stats("proxy", rtts, direct_p50, delay_ms, jitter_ms, loss)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.kernel_loss:
        loss = KERNEL_LOSS_PERCENT / 100
        row = stats("kernel", kernel_loss(args.round_trips), direct_p50, 0.0, 0.0, loss)
        rows.append(row)
        print(json.dumps(row), flush=True)
    server.close()
    if not args.json_only:
        print_table(
            f"round trips of 64 bytes every {PACE_S * 1e3:g} ms, {args.round_trips} each (ms)",
            rows,
            "link | delay=delay_ms:g | jitter=jitter_ms:g | loss:g | p50=rtt_p50_ms:.2f | p90=rtt_p90_ms:.1f"
            " | p99=rtt_p99_ms:.1f | max=rtt_max_ms:.1f | overhead=overhead_p50_ms:.2f | retransmitted:.1%",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
