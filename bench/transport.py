"""The wire against its peers: round trips and one-way throughput of one share-sized payload
over corral's wire and four others, in one run, each end its own OS process on 127.0.0.1.

Rows (``--rows``, all by default):

- ``zenoh-peer``: corral's wire, zenoh-python and msgspec, peer to peer, with corral's own
  session options (:mod:`corral.net.session`: a peer that listens, one that connects, multicast
  and shared memory off, the two-thread ``LOOP_RUNTIME``), its publishers' QoS (block,
  express, as the agents and the plant declare them) and its receivers
  (:func:`corral.net.receive.subscribe`: decode in the Zenoh callback, drop the malformed);
- ``zenoh-routed``: the same with both ends clients of a ``corral router`` process;
- ``cyclonedds``: Cyclone DDS's Python binding (PyPI ``cyclonedds``), the middleware under
  ROS 2: reliable, volatile, keep-all (every message arrives and a writer waits for its
  reader, as corral's block congestion control does; rclpy's default, keep-last 10, lost
  35-80 % of the one-way run here to a Python reader, variant ``keep-last-10``), the
  encoded Share in an IDL ``uint8[120]`` with its length (``bench/transport_dds.py``),
  unicast discovery on loopback, a wait set on each reader;
- ``dora``: two dora-rs Python nodes (PyPI ``dora-rs``, ``dora-rs-cli``), ``dora run`` of
  ``bench/transport_dora/dataflow.yml`` (the ``dora run`` process is the daemon that
  routes between them);
- ``tcp``: raw TCP on loopback, length-prefixed frames, TCP_NODELAY, blocking sockets: the
  floor for two Python processes.

Every message is a corral ``Share`` (realistic floats, 87 bytes in msgpack) that its sender
encodes and its receiver decodes (msgspec, except where a variant says otherwise). Each
row: the pong end starts and says it is ready; the ping end says hello until one comes
back, then times ``--warmup`` + ``--rounds`` round trips one at a time (each waits for its
echo; p50, p99 of the timed ones), then sends as fast as it can for ``--duration`` s
while the pong end counts what arrives; the one-way throughput is what the pong end
received over the time from its first to its last message. A row whose library is not
installed prints "not installed". ``--variants zenoh-peer,cyclonedds`` also runs the
variants of those rows (:data:`ZENOH_VARIANTS`, :data:`DDS_VARIANTS`) that took apart
where corral's time goes. Rows and variants are interleaved in each of ``--repeats``.

    python bench/transport.py [--rows zenoh-peer,...] [--rounds 5000] [--warmup 500]
        [--duration 2] [--repeats 3] [--variants ROW,...] [--json]

Prints one JSON line per run, one JSON line of medians (with the date, the CPUs, and
what else ran: the other processes' CPU over the run), then a table (not with --json).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import queue
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.proc_cpu import TICK_S, machine_ticks, stat_cpu_s  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.codec import decoder, encode  # noqa: E402
from corral.messages import Share  # noqa: E402

ROWS = ("zenoh-peer", "zenoh-routed", "cyclonedds", "dora", "tcp")
LABELS = {
    "zenoh-peer": "corral, peer to peer",
    "zenoh-routed": "corral, via corral router",
    "cyclonedds": "Cyclone DDS (Python)",
    "dora": "dora-rs (Python nodes)",
    "tcp": "raw TCP (floor)",
}
DORA_FLOW = ROOT / "bench" / "transport_dora" / "dataflow.yml"

# -- the protocol both ends speak: every message is a Share; its tick says what it is ----
BURST, END, QUIT = -1, -2, -3  # a throughput message; "how many came?"; "stop" (acknowledged)
HELLO = 1 << 40  # + attempt: the handshake before anything is timed
HELLO_WAIT_S = 0.05  # between hellos (a link, a route or a discovery still on its way)
HELLO_TRIES = 400
WAIT_S = 10.0  # a round trip taking longer than this fails the run
COUNT_WAIT_S = 120.0  # and the count after the one-way run
END_AGAIN_S = 2.0
PBAR = (0.41421356237309503, -1.7320508075688772, 1.2247448713915890)
PBAR_DOT = (0.0123456789012345, -0.0234567890123456, 0.0034567890123457)


def share(tick: int, t_s: float = 0.0) -> Share:
    return Share(tick, t_s, PBAR, PBAR_DOT, 0.7853981633974483, -0.0123456789012345)


class Tick(NamedTuple):
    """What the bench reads of a message."""

    tick: int
    t_s: float


class Codec(NamedTuple):
    encode: Callable[[int, float], bytes]  # (tick, t_s) -> payload
    decode: Callable[[bytes], object]  # payload -> an object with .tick, .t_s (or Rejected)


def msgspec_codec() -> Codec:
    """corral's: the Share encoded and decoded by corral.codec."""
    return Codec(lambda tick, t_s: encode(share(tick, t_s)), decoder(Share))


def raw_codec() -> Codec:
    """No encoding: tick and t_s packed in the first 16 of as many bytes as a Share's."""
    import struct

    pack, unpack = struct.Struct("<qd").pack, struct.Struct("<qd").unpack_from
    pad = bytes(len(encode(share(0))) - 16)
    return Codec(lambda tick, t_s: pack(tick, t_s) + pad, lambda payload: Tick(*unpack(payload)))


class Pong:
    """The echoing end: echoes ticks >= 0, counts BURSTs, answers each END with
    Tick(count so far, seconds from the first to the last BURST) and QUIT with QUIT."""

    def __init__(self, send: Callable[[int, float], None]):
        self.send = send
        self.count, self.first_ns, self.last_ns = 0, 0, 0

    def handle(self, tick: int) -> bool:
        """Handle one message; False once it was QUIT."""
        if tick == BURST:
            self.last_ns = time.perf_counter_ns()
            if not self.count:
                self.first_ns = self.last_ns
            self.count += 1
        elif tick >= 0:
            self.send(tick, 0.0)
        elif tick == END:
            self.send(self.count, (self.last_ns - self.first_ns) / 1e9)
        else:
            self.send(QUIT, 0.0)
            return False
        return True


Recv = Callable[[Optional[float]], Optional[Tick]]  # timeout (None: WAIT_S) -> message or None


def ping(send: Callable[[int, float], None], recv: Recv, *, rounds: int, warmup: int, duration_s: float) -> dict:
    """The timing end (see the module docstring); its result."""
    for attempt in range(HELLO_TRIES):
        send(HELLO + attempt, 0.0)
        if recv(HELLO_WAIT_S) is not None:
            break
    else:
        raise RuntimeError(f"no answer to {HELLO_TRIES} hellos")
    rtt = []
    for k in range(warmup + rounds):
        t0 = time.perf_counter_ns()
        send(k, 0.0)
        while True:  # (a late echo of a hello is skipped)
            got = recv(None)
            if got is None:
                raise RuntimeError(f"no echo of round trip {k} in {WAIT_S} s")
            if got.tick == k:
                break
        rtt.append(time.perf_counter_ns() - t0)
    sent, t_stop = 0, time.perf_counter() + duration_s
    t0 = time.perf_counter()
    while time.perf_counter() < t_stop:
        for _ in range(32):
            send(BURST, 0.0)
        sent += 32
    send_s = time.perf_counter() - t0
    t_end = time.monotonic()
    while True:  # again every END_AGAIN_S: what is queued may take a while, and an END may be lost
        send(END, 0.0)
        got = recv(END_AGAIN_S)
        if got is not None or time.monotonic() > t_end + COUNT_WAIT_S:
            break
    if got is None:
        raise RuntimeError(f"no count back in {COUNT_WAIT_S} s")
    received, span_s = got.tick, got.t_s
    send(QUIT, 0.0)
    recv(1.0)  # its acknowledgement (a pong that leaves before we close is fine too)
    timed = np.array(rtt[warmup:], dtype=np.float64) / 1e3
    p50, p99 = np.percentile(timed, [50, 99])
    return {
        "rounds": rounds,
        "p50_us": float(p50),
        "p99_us": float(p99),
        "mean_us": float(timed.mean()),
        "sent": sent,
        "received": received,
        "loss": 1.0 - received / sent,
        "msg_per_s": (received - 1) / span_s if received > 1 and span_s > 0 else None,
        "send_msg_per_s": sent / send_s,
    }


# -- raw TCP ---------------------------------------------------------------------------------
class Frames:
    """Length-prefixed frames (4 bytes, little-endian) on a blocking socket."""

    def __init__(self, sock: socket.socket):
        self.sock, self.buf, self.pos, self.timeout = sock, bytearray(), 0, -1.0
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def send(self, payload: bytes) -> None:
        self.sock.sendall(len(payload).to_bytes(4, "little") + payload)

    def read(self, timeout: Optional[float]) -> Optional[bytes]:
        buf = self.buf
        while True:
            have = len(buf) - self.pos
            if have >= 4:
                n = int.from_bytes(buf[self.pos : self.pos + 4], "little")
                if have >= 4 + n:
                    frame = bytes(buf[self.pos + 4 : self.pos + 4 + n])
                    self.pos += 4 + n
                    if self.pos > 1 << 16:
                        del buf[: self.pos]
                        self.pos = 0
                    return frame
            if timeout != self.timeout:
                self.sock.settimeout(timeout)
                self.timeout = timeout
            try:
                chunk = self.sock.recv(1 << 16)
            except TimeoutError:
                return None
            if not chunk:
                raise EOFError("the other end closed")
            buf += chunk


def tcp_end(role: str, addr: str, params: dict) -> None:
    codec = msgspec_codec()
    host, port = addr.rsplit(":", 1)
    if role == "pong":
        with socket.create_server((host, int(port))) as server:
            print(f"ready {host}:{server.getsockname()[1]}", flush=True)
            sock, _ = server.accept()
        frames = Frames(sock)
        pong = Pong(lambda tick, t_s: frames.send(codec.encode(tick, t_s)))
        while pong.handle(codec.decode(frames.read(None)).tick):
            pass
    else:
        frames = Frames(socket.create_connection((host, int(port))))

        def recv(timeout: Optional[float]) -> Optional[Tick]:
            payload = frames.read(WAIT_S if timeout is None else timeout)
            return None if payload is None else codec.decode(payload)

        print(json.dumps(ping(lambda tick, t_s: frames.send(codec.encode(tick, t_s)), recv, **params)), flush=True)
    frames.sock.close()


# -- Zenoh: corral's wire ------------------------------------------------------------------------
@dataclass(frozen=True)
class ZenohVariant:
    """One way of running corral's wire; the default is corral's own."""

    what: str
    express: bool = True
    congestion: str = "BLOCK"
    priority: Optional[str] = None  # zenoh.Priority name; None: the default (DATA)
    runtime: Optional[str] = None  # ZENOH_RUNTIME of both ends; None: corral's LOOP_RUNTIME
    config: tuple[tuple[str, str], ...] = ()  # (key, JSON5) set on both ends' configs
    receive: str = "callback"  # callback (net.receive.subscribe) | channel (a FIFO handler, recv())
    codec: str = "msgspec"  # msgspec | raw


ONE_THREAD = (
    "(rx: (handover: app), acc: (handover: app), net: (handover: app), tx: (handover: app), app: (worker_threads: 1))"
)
ZENOH_VARIANTS = {
    "corral": ZenohVariant("corral's options (corral/net/session.py), block + express puts, decode in the callback"),
    "no-express": ZenohVariant("puts not express (Zenoh may batch them)", express=False),
    "drop": ZenohVariant("congestion control drop instead of block", congestion="DROP"),
    "real-time": ZenohVariant("puts at priority REAL_TIME", priority="REAL_TIME"),
    "zenoh-runtime": ZenohVariant("Zenoh's default runtime threads instead of LOOP_RUNTIME", runtime="()"),
    "one-thread": ZenohVariant("the whole Zenoh runtime on one thread", runtime=ONE_THREAD),
    "no-batching": ZenohVariant("batching off", config=(("transport/link/tx/queue/batching/enabled", "false"),)),
    "no-qos": ZenohVariant(
        "one priority queue (transport/unicast/qos off)", config=(("transport/unicast/qos/enabled", "false"),)
    ),
    "lowlatency": ZenohVariant(
        "Zenoh's low-latency transport (no QoS queues, no batching)",
        config=(("transport/unicast/lowlatency", "true"), ("transport/unicast/qos/enabled", "false")),
    ),
    "shm": ZenohVariant(
        "shared memory on, for every message (threshold 64 bytes)",
        config=(
            ("transport/shared_memory/enabled", "true"),
            ("transport/shared_memory/transport_optimization/message_size_threshold", "64"),
        ),
    ),
    "channel": ZenohVariant(
        "ping end receives with a FIFO channel and recv() instead of a callback", receive="channel"
    ),
    "raw": ZenohVariant("no msgspec: the same number of bytes, packed with struct", codec="raw"),
}


def zenoh_router(addr: str, variant: str) -> None:
    """What ``corral router --listen addr`` runs (corral/commands/router.py), the variant's config on
    top; until SIGTERM."""
    import signal

    import zenoh

    from corral.net.session import session_config, use_loop_runtime

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    use_loop_runtime()
    conf = session_config(mode="router", listen=[addr])
    for key, value in ZENOH_VARIANTS[variant].config:
        conf.insert_json5(key, value)
    with zenoh.open(conf):
        print(f"corral router listening on {addr}", flush=True)
        stop.wait()


def zenoh_end(role: str, row: str, addr: str, variant: str, params: dict) -> None:
    import zenoh

    from corral.net.receive import Counts, subscribe
    from corral.net.session import ZenohOptions, use_loop_runtime, zenoh_config

    v = ZENOH_VARIANTS[variant]
    if v.runtime is not None:
        os.environ["ZENOH_RUNTIME"] = v.runtime
    if role == "router":
        return zenoh_router(addr, variant)
    use_loop_runtime()
    if row == "zenoh-routed":
        options = ZenohOptions(connect=(addr,), mode="client")
    elif role == "pong":
        options = ZenohOptions(connect=(), listen=(addr,), mode="peer")
    else:
        options = ZenohOptions(connect=(addr,), mode="peer")
    conf = zenoh_config(options)
    for key, value in v.config:
        conf.insert_json5(key, value)
    codec = raw_codec() if v.codec == "raw" else msgspec_codec()
    out_key, in_key = ("bench/pong", "bench/ping") if role == "pong" else ("bench/ping", "bench/pong")
    qos = {"congestion_control": getattr(zenoh.CongestionControl, v.congestion), "express": v.express}
    if v.priority is not None:
        qos["priority"] = getattr(zenoh.Priority, v.priority)
    with zenoh.open(conf) as session:
        pub = session.declare_publisher(out_key, **qos)

        def send(tick: int, t_s: float) -> None:
            pub.put(codec.encode(tick, t_s))

        if role == "pong":
            pong, done = Pong(send), threading.Event()

            def on_message(message) -> None:
                if not pong.handle(message.tick):
                    done.set()

            sub = subscribe(session, in_key, codec.decode, on_message, Counts())
            print("ready", flush=True)
            done.wait()
        elif v.receive == "channel":
            sub = session.declare_subscriber(in_key, zenoh.handlers.FifoChannel(1 << 16))

            def recv(timeout: Optional[float]) -> Optional[Tick]:
                if timeout is None:
                    return codec.decode(sub.recv().payload.to_bytes())
                deadline = time.monotonic() + timeout  # only the hellos and the last ack wait so
                while time.monotonic() < deadline:
                    sample = sub.try_recv()
                    if sample is not None:
                        return codec.decode(sample.payload.to_bytes())
                    time.sleep(0.001)
                return None

            print(json.dumps(ping(send, recv, **params)), flush=True)
        else:
            inbox: queue.SimpleQueue = queue.SimpleQueue()
            sub = subscribe(session, in_key, codec.decode, inbox.put, Counts())

            def recv(timeout: Optional[float]) -> Optional[Tick]:
                try:
                    return inbox.get(timeout=WAIT_S if timeout is None else timeout)
                except queue.Empty:
                    return None

            print(json.dumps(ping(send, recv, **params)), flush=True)
        sub.undeclare()


# -- Cyclone DDS -----------------------------------------------------------------------------
@dataclass(frozen=True)
class DdsVariant:
    what: str
    history: int  # keep-last depth; 0: keep-all
    payload: str = "octets"  # octets (the encoded Share in uint8[120]) | sequence (sequence<octet>) | typed


DDS_VARIANTS = {
    "keep-all": DdsVariant("reliable, volatile, keep-all: every message arrives, as with corral's block", history=0),
    "keep-last-10": DdsVariant("reliable, volatile, keep-last 10: rclpy's default profile", history=10),
    "keep-last-1": DdsVariant("reliable, volatile, keep-last 1", history=1),
    "sequence": DdsVariant(
        "keep-all, the Share's bytes as a sequence<octet> (a list of ints)", history=0, payload="sequence"
    ),
    "typed": DdsVariant(
        "keep-all, an IDL struct of the Share's fields in CDR (cyclonedds.idl)", history=0, payload="typed"
    ),
}
# Discovery by unicast on loopback only (no multicast: as unreliable here as for Zenoh)
DDS_CONFIG = (
    '<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any"><General><Interfaces>'
    '<NetworkInterface address="127.0.0.1"/></Interfaces><AllowMulticast>false</AllowMulticast>'
    "</General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>50"
    '</MaxAutoParticipantIndex><Peers><Peer Address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
)


def dds_end(role: str, domain: int, variant: str, params: dict) -> None:
    os.environ.setdefault("CYCLONEDDS_URI", DDS_CONFIG)
    from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    from bench.transport_dds import BLOB_BYTES, Blob, BlobSequence, ShareIdl

    v = DDS_VARIANTS[variant]

    codec = msgspec_codec()
    if v.payload == "typed":
        kind = ShareIdl
        pbar, pbar_dot, yaw, yaw_rate = list(PBAR), list(PBAR_DOT), 0.7853981633974483, -0.0123456789012345

        def make(tick: int, t_s: float):
            return ShareIdl(tick, t_s, pbar, pbar_dot, yaw, yaw_rate)

        def read(sample) -> Tick:
            return Tick(sample.tick, sample.t_s)
    elif v.payload == "sequence":
        kind = BlobSequence

        def make(tick: int, t_s: float):
            return BlobSequence(codec.encode(tick, t_s))

        def read(sample) -> Tick:
            return codec.decode(bytes(sample.data))
    else:
        kind = Blob

        def make(tick: int, t_s: float):
            payload = codec.encode(tick, t_s)
            return Blob(len(payload), payload + bytes(BLOB_BYTES - len(payload)))

        def read(sample) -> Tick:
            return codec.decode(sample.data[: sample.size])

    history = Policy.History.KeepAll if v.history == 0 else Policy.History.KeepLast(v.history)
    # a keep-all writer waits for its reader up to max_blocking_time, then fails: as long as a round trip may take
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=WAIT_S)), Policy.Durability.Volatile, history)
    participant = DomainParticipant(domain)
    out_name, in_name = (
        ("corral_bench_pong", "corral_bench_ping") if role == "pong" else ("corral_bench_ping", "corral_bench_pong")
    )
    writer = DataWriter(participant, Topic(participant, out_name, kind, qos=qos), qos=qos)
    reader = DataReader(participant, Topic(participant, in_name, kind, qos=qos), qos=qos)
    waitset = WaitSet(participant)
    waitset.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
    pending: deque = deque()

    def send(tick: int, t_s: float) -> None:
        writer.write(make(tick, t_s))

    def recv(timeout: Optional[float]) -> Optional[Tick]:
        deadline = time.monotonic() + (WAIT_S if timeout is None else timeout)
        while not pending:
            pending.extend(reader.take(N=256))
            if pending:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            waitset.wait(duration(seconds=left))
        return read(pending.popleft())

    if role == "pong":
        pong = Pong(send)
        print("ready", flush=True)
        while pong.handle(recv(3600.0).tick):
            pass
    else:
        print(json.dumps(ping(send, recv, **params)), flush=True)


# -- dora-rs: the two nodes of bench/transport_dora call this --------------------------------
def dora_end(role: str) -> None:
    from dora import Node

    node = Node()
    codec = msgspec_codec()
    output = "request" if role == "ping" else "reply"

    def send(tick: int, t_s: float) -> None:
        node.send_output(output, codec.encode(tick, t_s))

    def recv(timeout: Optional[float]) -> Optional[Tick]:
        while True:
            event = node.next(WAIT_S if timeout is None else timeout)
            if event is None or event["type"] in ("STOP", "ERROR", "INPUT_CLOSED"):
                return None
            if event["type"] == "INPUT":
                return codec.decode(event["value"].to_numpy())

    if role == "pong":
        pong = Pong(send)
        while True:
            got = recv(3600.0)
            if got is None or not pong.handle(got.tick):
                break
    else:
        params = json.loads(os.environ["CORRAL_BENCH_PARAMS"])
        result = ping(send, recv, **params)
        Path(os.environ["CORRAL_BENCH_OUT"]).write_text(json.dumps(result))


# -- the conductor --------------------------------------------------------------------------
def installed(row: str) -> bool:
    if row == "cyclonedds":
        return importlib.util.find_spec("cyclonedds") is not None
    if row == "dora":
        return importlib.util.find_spec("dora") is not None and dora_cli() is not None
    return True


def dora_cli() -> Optional[str]:
    beside = Path(sys.executable).parent / "dora"
    return str(beside) if beside.exists() else shutil.which("dora")


class Child:
    """A process this script started, its stdout lines read by a thread."""

    def __init__(self, argv: list[str], env: Optional[dict] = None):
        self.proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        self.err: list[str] = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self.err.append), daemon=True).start()

    @staticmethod
    def _pump(stream, put) -> None:
        for line in stream:
            put(line.rstrip("\n"))
        put(None)

    def line(self, timeout_s: float) -> str:
        """Its next line of stdout."""
        try:
            line = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            line = None
        if line is None:
            why = "exited" if self.proc.poll() is not None else f"no line in {timeout_s} s"
            raise RuntimeError(f"{self.proc.args[1:6]}: {why}; stderr: {self.stderr()}")
        return line

    def stderr(self) -> str:
        return "\n".join(x for x in self.err if x)[-2000:]

    def end(self, timeout_s: float = 5.0) -> None:
        """Wait for it to leave; past ``timeout_s``, terminate it (by its PID), then kill it."""
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def end_argv(role: str, row: str, addr: str, variant: str, params: dict) -> list[str]:
    argv = [sys.executable, str(Path(__file__).resolve()), "--end", role, "--row", row, "--addr", addr]
    return argv + ["--variant", variant, "--params", json.dumps(params)]


def run_row(row: str, variant: str, params: dict, tmp: Path) -> dict:
    """One run of one row: its ping end's result."""
    if row == "dora":
        return run_dora(params, tmp)
    from corral.net.session import free_port

    children: list[Child] = []
    try:
        if row == "zenoh-routed":
            addr = f"tcp/127.0.0.1:{free_port()}"
            v = ZENOH_VARIANTS[variant]
            env = dict(os.environ, ZENOH_RUNTIME=v.runtime) if v.runtime is not None else None
            if v.config:  # corral router's own config, with the variant's on top
                router = Child(end_argv("router", row, addr, variant, params), env=env)
            else:
                router = Child([sys.executable, "-m", "corral", "router", "--listen", addr], env=env)
            children.append(router)
            if not router.line(30).startswith("corral router listening"):
                raise RuntimeError("corral router did not start")
        elif row == "zenoh-peer":
            addr = f"tcp/127.0.0.1:{free_port()}"
        elif row == "cyclonedds":
            addr = str(int.from_bytes(os.urandom(1), "little") % 100 + 1)  # a domain of our own
        else:
            addr = "127.0.0.1:0"
        pong = Child(end_argv("pong", row, addr, variant, params))
        children.append(pong)
        ready = pong.line(60)
        if not ready.startswith("ready"):
            raise RuntimeError(f"pong end: {ready}")
        if row == "tcp":
            addr = ready.split()[1]
        ping_end = Child(end_argv("ping", row, addr, variant, params))
        children.append(ping_end)
        result = json.loads(ping_end.line(600))
        return result
    finally:
        for child in reversed(children):
            child.end()


def run_dora(params: dict, tmp: Path) -> dict:
    out = tmp / f"dora-{time.monotonic_ns()}.json"
    env = dict(os.environ, CORRAL_BENCH_PARAMS=json.dumps(params), CORRAL_BENCH_OUT=str(out))
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # the nodes' python
    here = DORA_FLOW.parent  # dora run keeps its logs in out/ beside the dataflow: a copy of it in tmp
    text = DORA_FLOW.read_text().replace("path: ping.py", f"path: {here / 'ping.py'}")
    flow_file = tmp / "dataflow.yml"
    flow_file.write_text(text.replace("path: pong.py", f"path: {here / 'pong.py'}"))
    flow = Child([dora_cli(), "run", str(flow_file)], env=env)
    try:
        flow.end(timeout_s=600)
    finally:
        flow.end()
    if not out.exists():
        lines = []
        while not flow.lines.empty():
            lines.append(flow.lines.get() or "")
        raise RuntimeError(f"dora run wrote no result: {' / '.join(lines[-20:])} {flow.stderr()}")
    return json.loads(out.read_text())


def cpu_seconds() -> tuple[float, dict[int, tuple[str, float]]]:
    """The machine's busy CPU seconds so far, and every process's (command, CPU seconds)."""
    fields = machine_ticks()
    busy = (sum(fields) - fields[3] - fields[4]) * TICK_S
    procs = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        procs[int(entry.name)] = (cmd[:90] or stat.split("(", 1)[1].rsplit(")", 1)[0], stat_cpu_s(stat))
    return busy, procs


def what_else_ran(start: tuple, end: tuple, wall_s: float, ours_s: float) -> dict:
    """The other processes' share of the CPUs over the run (this script and its children
    taken out), and the busiest of them."""
    (busy0, procs0), (busy1, procs1) = start, end
    mine = {os.getpid()}
    busiest = []
    for pid, (cmd, cpu) in procs1.items():
        if pid in mine:
            continue
        used = cpu - procs0.get(pid, (cmd, 0.0))[1]
        if used > 0.02 * wall_s:
            busiest.append({"cmd": cmd, "cores": round(used / wall_s, 3)})
    busiest.sort(key=lambda p: -p["cores"])
    others = max(0.0, (busy1 - busy0 - ours_s) / wall_s)
    return {"other_processes_cores": round(others, 2), "busiest": busiest[:8]}


def median_row(runs: list[dict]) -> dict:
    def med(key: str):
        values = [r[key] for r in runs if r.get(key) is not None]
        return statistics.median(values) if values else None

    return {k: med(k) for k in ("p50_us", "p99_us", "mean_us", "msg_per_s", "send_msg_per_s", "loss")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated, of {', '.join(ROWS)}")
    ap.add_argument("--rounds", type=int, default=5000, help="timed round trips per run (default 5000)")
    ap.add_argument("--warmup", type=int, default=500, help="untimed round trips first (default 500)")
    ap.add_argument("--duration", type=float, default=2.0, help="seconds of one-way sending per run (default 2)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--variants", default="", help="also run the variants of these rows (zenoh-peer, zenoh-routed, cyclonedds)"
    )
    ap.add_argument("--only", default="", help="with --variants: only these variants (comma-separated)")
    ap.add_argument("--json", "--json-only", dest="json_only", action="store_true", help="JSON lines only, no table")
    ap.add_argument("--end", choices=("ping", "pong", "router"), help=argparse.SUPPRESS)
    ap.add_argument("--row", help=argparse.SUPPRESS)
    ap.add_argument("--addr", help=argparse.SUPPRESS)
    ap.add_argument("--variant", help=argparse.SUPPRESS)
    ap.add_argument("--params", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.end is not None:  # one end of a row, started by the conductor below
        params = json.loads(args.params)
        if args.row == "tcp":
            tcp_end(args.end, args.addr, params)
        elif args.row == "cyclonedds":
            dds_end(args.end, int(args.addr), args.variant, params)
        else:
            zenoh_end(args.end, args.row, args.addr, args.variant, params)
        return 0

    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    unknown = set(rows) - set(ROWS)
    if unknown:
        ap.error(f"unknown rows {sorted(unknown)}")
    default = {"zenoh-peer": "corral", "zenoh-routed": "corral", "cyclonedds": "keep-all"}
    plan = [(row, default.get(row, "-")) for row in rows]
    more = {"zenoh-peer": ZENOH_VARIANTS, "zenoh-routed": ZENOH_VARIANTS, "cyclonedds": DDS_VARIANTS}
    for row in (r.strip() for r in args.variants.split(",") if r.strip()):
        only = [name for name in args.only.split(",") if name] or list(more[row])
        plan += [(row, name) for name in more[row] if name in only and (row, name) not in plan]
    params = {"rounds": args.rounds, "warmup": args.warmup, "duration_s": args.duration}
    missing = {row for row, _ in plan if not installed(row)}
    runs: dict[tuple[str, str], list[dict]] = {key: [] for key in plan if key[0] not in missing}
    date = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    start, t0, ours0 = cpu_seconds(), time.monotonic(), os.times()
    with tempfile.TemporaryDirectory() as tmp_name:
        for k in range(args.repeats):
            for row, variant in runs:  # interleaved: a drift of the machine hits every row alike
                line = {"bench": "transport", "repeat": k, "row": row, "variant": variant}
                try:
                    result = run_row(row, variant, params, Path(tmp_name))
                except (RuntimeError, json.JSONDecodeError) as exc:  # the run is left out, and said so
                    print(json.dumps({**line, "error": str(exc)[-1500:]}), flush=True)
                    continue
                runs[(row, variant)].append(result)
                print(json.dumps({**line, **result}), flush=True)
    ours1 = os.times()
    ours_s = sum(ours1[:4]) - sum(ours0[:4])
    load = what_else_ran(start, cpu_seconds(), time.monotonic() - t0, ours_s)
    table = []
    for row, variant in plan:
        entry = {"row": row, "label": LABELS[row], "variant": variant, "runs": len(runs.get((row, variant), []))}
        if row in missing:
            entry.update(status="not installed", p50_us=None, p99_us=None, mean_us=None, msg_per_s=None)
            entry.update(send_msg_per_s=None, loss=None)
        else:
            entry.update(status="ok" if entry["runs"] else "failed", **median_row(runs[(row, variant)]))
        table.append(entry)
    summary = {
        "bench": "transport",
        "date": date,
        "cpus": os.cpu_count(),
        "payload_bytes": len(encode(share(params["rounds"]))),
        **params,
        "repeats": args.repeats,
        "load": load,
        "rows": [e for e in table if e["variant"] == default.get(e["row"], "-")],
        "variants": [e for e in table if e["variant"] != default.get(e["row"], "-")],
    }
    print(json.dumps(summary))
    if not args.json_only:
        table.sort(key=lambda e: (ROWS.index(e["row"]), e["variant"] != default.get(e["row"], "-")))  # stable
        for e in table:
            e["what"] = e["label"] if e["variant"] in ("-", default.get(e["row"])) else f"  {e['variant']}"
            if e["status"] != "ok":
                e["what"] += f": {e['status']}"
        columns = "transport=what:<34 | p50 us=p50_us:.0f | p99 us=p99_us:.0f | msg/s=msg_per_s:,.0f"
        columns += " | sent msg/s=send_msg_per_s:,.0f | loss=loss:.1%"
        title = (
            f"ping-pong round trip and one-way throughput, {summary['payload_bytes']}-byte Share, 127.0.0.1, "
            f"{date}, {os.cpu_count()} CPUs, median of {args.repeats} ({args.rounds} round trips, {args.duration:g} s)"
        )
        print_table(title, [e for e in table], columns)
        print(f"\nother processes meanwhile: {load['other_processes_cores']:.2f} cores on average")
        for p in load["busiest"]:
            print(f"  {p['cores']:.2f}  {p['cmd']}")
        for row, variant in plan:
            if row in more and variant != default[row]:
                print(f"{row} {variant}: {more[row][variant].what}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
