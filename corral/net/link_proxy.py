"""A TCP proxy that adds link faults in wall time: delay, jitter, loss (as TCP turns it into
latency) and stalls, per :mod:`corral.faults.link`, between one process and its router.

:class:`LinkProxy` runs on an asyncio event loop. For every connection it accepts it opens
one to the upstream address and forwards both directions, each through its own FIFO delay
line (:class:`corral.faults.link.DelayLine`): a reader task stamps every chunk it reads
with its departure time, a writer task sends the chunks in order when they are due and no
stall holds them. An end of stream is forwarded the same way, behind the data, as a
half-close. A direction holds at most :data:`MAX_QUEUED_BYTES` (then its reader stops
reading, and the sender's TCP window fills as it would on a slow link). A connection whose
upstream cannot be reached is closed at once.

It is not a Zenoh process and knows nothing of Zenoh's framing: it delays whatever bytes
pass, TLS included. Settings change while it runs (:meth:`LinkProxy.request`, thread-safe):
a new delay applies to chunks read from then on; a stall takes effect at once.
:class:`ProxyThread` runs one on a thread of its own (the tests, ``bench/link_proxy.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import socket
import threading
from collections import deque
from collections.abc import Callable
from typing import Optional

import msgspec

from corral.faults.link import DelayLine, LinkReply, LinkRequest, LinkSettings, Stalls, apply_request, is_change

MAX_QUEUED_BYTES = 4 << 20  # per direction and connection
READ_BYTES = 1 << 16


class _Direction:
    """One direction of one connection: a queue of (due, bytes or None for the end)."""

    def __init__(self, proxy: LinkProxy, name: str, reader: asyncio.StreamReader, writer: asyncio.StreamWriter):
        self.proxy, self.name, self.reader, self.writer = proxy, name, reader, writer
        self.line = DelayLine(random.Random(proxy.rng.random()))
        self.queue: deque[tuple[float, Optional[bytes]]] = deque()
        self.queued_bytes = 0
        self.wake = asyncio.Event()  # something queued, a setting changed, or room made
        self.room = asyncio.Event()
        self.room.set()

    async def read(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            while True:
                data = await self.reader.read(READ_BYTES)
                now = loop.time()
                due = self.line.due(now, self.proxy.settings)
                self._revise(self.line.revised_s)
                self.queue.append((due, data or None))
                self.wake.set()
                if not data:
                    return
                self.queued_bytes += len(data)
                self.proxy.counts[f"{self.name}_chunks"] += 1
                self.proxy.counts[f"{self.name}_bytes"] += len(data)
                if self.queued_bytes > MAX_QUEUED_BYTES:
                    self.room.clear()
                    await self.room.wait()
        except (ConnectionError, OSError):
            self.queue.append((loop.time(), None))
            self.wake.set()

    def _revise(self, dues_s: list[float]) -> None:
        """Move the newest queued chunks' departures to ``dues_s`` (oldest first): a later
        chunk found their loss. Those already sent keep theirs."""
        for back, due_s in enumerate(reversed(dues_s), start=1):
            if back > len(self.queue):
                return
            self.queue[-back] = (due_s, self.queue[-back][1])

    async def write(self) -> None:
        loop = asyncio.get_running_loop()
        proxy = self.proxy
        while True:
            while not self.queue:
                self.wake.clear()
                await self.wake.wait()
            held = False
            while True:
                due, data = self.queue[0]  # (its due moves earlier when a later chunk finds its loss)
                now = loop.time()
                until = max(due, proxy.stalls.held_until(max(now, due)) or due)
                if until <= now:
                    break
                held = held or until > due
                self.wake.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.wake.wait(), until - now)
            self.queue.popleft()
            if held:
                proxy.counts[f"{self.name}_stalled_chunks"] += 1
            if data is None:
                if self.writer.can_write_eof():
                    self.writer.write_eof()
                return
            self.writer.write(data)
            self.queued_bytes -= len(data)
            if self.queued_bytes <= MAX_QUEUED_BYTES:
                self.room.set()
            await self.writer.drain()


class LinkProxy:
    """Listens on ``listen`` (host, port; port 0: any free one, see :attr:`port`) and
    forwards every connection to ``upstream`` (host, port) with ``settings``' faults.
    ``on_request``, if given, is called (on the loop) after every accepted change."""

    def __init__(
        self,
        listen: tuple[str, int],
        upstream: tuple[str, int],
        settings: Optional[LinkSettings] = None,
        *,
        target: str = "",
        seed: Optional[int] = None,
        on_request: Optional[Callable[[LinkSettings], None]] = None,
    ) -> None:
        self.listen, self.upstream, self.target = listen, upstream, target
        self.settings = settings = settings or LinkSettings()
        self.stalls = Stalls(settings.stalls)
        self.rng = random.Random(seed)
        self.on_request = on_request
        self.counts: dict[str, int] = {
            "connections": 0,
            "refused": 0,  # accepted connections whose upstream could not be reached
            "open": 0,
            "up_chunks": 0,
            "up_bytes": 0,
            "up_stalled_chunks": 0,
            "down_chunks": 0,
            "down_bytes": 0,
            "down_stalled_chunks": 0,
            "up_lost": 0,
            "down_lost": 0,
            "changes": 0,  # accepted live changes of the settings (corral link)
        }
        self.directions: list[_Direction] = []
        self.handlers: set[asyncio.Task] = set()
        self.loop: Optional[asyncio.AbstractEventLoop] = None
        self.server: Optional[asyncio.base_events.Server] = None
        self.port = listen[1]
        self._lost_closed = {"up": 0, "down": 0}  # losses of connections that have ended

    # -- the run's clock --------------------------------------------------------------------
    def anchor(self, zero_monotonic_s: float) -> None:
        """The run's clock 0 (the plant's tick 0) was at ``zero_monotonic_s``, on
        ``time.monotonic``'s clock, which is the event loop's (thread-safe)."""
        self._call(lambda: (self.stalls.anchor(zero_monotonic_s), self._wake_all()))

    def run_clock_s(self) -> Optional[float]:
        if self.stalls.zero_s is None or self.loop is None:
            return None
        return self.loop.time() - self.stalls.zero_s

    # -- control ----------------------------------------------------------------------------
    def request(self, request: LinkRequest, timeout_s: float = 5.0) -> LinkReply:
        """Apply ``request`` (from any thread but the loop's) and say what is in force."""
        assert self.loop is not None
        return asyncio.run_coroutine_threadsafe(self._request(request), self.loop).result(timeout_s)

    async def _request(self, request: LinkRequest) -> LinkReply:
        try:
            new = apply_request(self.settings, request)
        except ValueError as exc:
            return self.reply(False, str(exc))
        if request.clear:
            self.stalls.clear()
        self.settings = msgspec.structs.replace(new, stalls=self.stalls.scheduled)
        self.counts["changes"] += is_change(request)  # (a request that only asks changes nothing)
        if request.stall_s is not None:
            assert self.loop is not None
            self.stalls.now(self.loop.time(), request.stall_s)
        self._wake_all()
        if self.on_request is not None:
            self.on_request(self.settings)
        return self.reply(True, "accepted")

    def reply(self, accepted: bool, reason: str) -> LinkReply:
        now = self.loop.time() if self.loop is not None else 0.0
        shown = msgspec.structs.replace(self.settings, stalls=self.stalls.on_run_clock(now))
        return LinkReply(accepted, reason, self.target, shown, self.run_clock_s(), self.snapshot_counts())

    def snapshot_counts(self) -> dict[str, int]:
        counts = dict(self.counts)
        for way in ("up", "down"):
            counts[f"{way}_lost"] = self._lost_closed[way] + sum(d.line.lost for d in self.directions if d.name == way)
        return counts

    def _wake_all(self) -> None:
        for d in self.directions:
            d.wake.set()

    def _call(self, fn: Callable[[], object]) -> None:
        if self.loop is None:
            fn()
        else:
            self.loop.call_soon_threadsafe(fn)

    # -- serving ----------------------------------------------------------------------------
    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.server = await asyncio.start_server(self._handle, self.listen[0], self.listen[1])
        self.port = self.server.sockets[0].getsockname()[1]

    async def serve(self, stop: asyncio.Event) -> None:
        """Start, then serve until ``stop`` is set; then close every connection."""
        await self.start()
        await stop.wait()
        await self.close()

    async def close(self) -> None:
        """Stop listening and end every connection (abortively: a proxy that stops is a cut link)."""
        if self.server is not None:
            self.server.close()
        handlers = list(self.handlers)
        for t in handlers:
            t.cancel()
        await asyncio.gather(*handlers, return_exceptions=True)

    async def _handle(self, client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self.handlers.add(task)
        try:
            await self._forward(client_r, client_w)
        except asyncio.CancelledError:
            pass
        finally:
            self.handlers.discard(task)

    async def _forward(self, client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        self.counts["connections"] += 1
        try:
            up_r, up_w = await asyncio.open_connection(*self.upstream)
        except OSError:
            self.counts["refused"] += 1
            client_w.transport.abort()
            return
        for w in (client_w, up_w):
            sock = w.get_extra_info("socket")
            if sock is not None:  # corral's messages are small: no Nagle on either leg
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        up = _Direction(self, "up", client_r, up_w)
        down = _Direction(self, "down", up_r, client_w)
        self.directions += [up, down]
        self.counts["open"] += 1
        tasks = [asyncio.ensure_future(c) for c in (up.read(), up.write(), down.read(), down.write())]
        try:
            # the two writers end with their direction's end of stream, or fail when a side breaks
            writers = asyncio.gather(tasks[1], tasks[3])
            await writers
        except (ConnectionError, OSError):
            pass
        finally:
            for t in tasks:
                t.cancel()
            for w in (client_w, up_w):
                w.transport.abort()
            self.counts["open"] -= 1
            for d in (up, down):
                self._lost_closed[d.name] += d.line.lost
                self.directions.remove(d)


class ProxyThread:
    """A :class:`LinkProxy` on an event loop of its own thread: ``with ProxyThread(...) as p``
    listens at once (``p.port``) and stops at the end of the block."""

    def __init__(self, *args, **kwargs) -> None:
        self.proxy = LinkProxy(*args, **kwargs)
        self._stop: Optional[asyncio.Event] = None
        self._started = threading.Event()
        self._error: list[BaseException] = []
        self.thread = threading.Thread(target=self._run, name="link-proxy", daemon=True)

    def _run(self) -> None:
        async def main() -> None:
            self._stop = asyncio.Event()
            try:
                await self.proxy.start()
            except BaseException as exc:
                self._error.append(exc)
                self._started.set()
                return
            self._started.set()
            await self._stop.wait()
            await self.proxy.close()

        asyncio.run(main())

    def __enter__(self) -> LinkProxy:
        self.thread.start()
        if not self._started.wait(10.0) or self._error:
            raise RuntimeError(f"the link proxy did not start: {self._error}")
        return self.proxy

    def __exit__(self, *exc) -> None:
        loop = self.proxy.loop
        if loop is not None and self._stop is not None:
            loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(10.0)
