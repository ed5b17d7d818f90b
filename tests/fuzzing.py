"""Fuzzing a running swarm: payloads for every key that no receiver may take, and a foreign
Zenoh client that puts them (tests/test_fuzz.py, and bench/fuzz.py for the long runs).

Per key, a seeded mix of
- random bytes;
- valid msgpack (JSON for edit requests) of the wrong shape;
- the right shape with NaN, +-inf, huge and negative values (in any tick, the current one
  included: values are checked before ticks);
- the right shape and sane values but a tick far in the future or in the past, or an old
  configuration version;
sent as fast as one client can (a flood).

What an open network cannot tell from the real thing is a message right in shape, values and
tick (a well-formed share of the current tick): that is the impostor that ``--secure``
stops, so the generators never make one. Past ticks are taken below the current tick less
the plant's hold window, future ticks at least a million ticks ahead and never two in a row.
"""

from __future__ import annotations

import math
import random
import threading
from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from corral import keys
from corral.codec import encode
from corral.config import initial_config
from corral.messages import AttitudeCommand, Config, EdgeWeight, Share, State, Status, TorqueCommand
from corral.net.session import client_config
from corral.scenario import Scenario

BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300)
PAST_MARGIN_TICKS = 50  # past ticks are this far behind the current tick, at least


def _bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(0, 80))


def _wrong_shape(rng: random.Random) -> Any:
    """A msgpack-able object that is no corral message (no map with a "paused" key)."""
    kind = rng.randrange(6)
    if kind == 0:
        return rng.randrange(-(2**63), 2**63)
    if kind == 1:
        return rng.choice(["", "state", "x" * rng.randrange(100)])
    if kind == 2:
        return [rng.random() for _ in range(rng.randrange(0, 12))]
    if kind == 3:
        return {f"k{rng.randrange(99)}": rng.random() for _ in range(rng.randrange(0, 5))}
    if kind == 4:
        return [[rng.random()] * 3, "torque", None, True]
    return ["torque", rng.randrange(100), "x", [1, 2]]


def _bad(rng: random.Random) -> float:
    return rng.choice(BAD_FLOATS)


def _vec(rng: random.Random, n: int, spoil: bool) -> tuple[float, ...]:
    values = [rng.uniform(-1.0, 1.0) for _ in range(n)]
    if spoil:
        values[rng.randrange(n)] = _bad(rng)
    return tuple(values)


class Payloads:
    """Payload generators per key kind, for the swarm of ``scenario``; ``tick()`` is the
    current plant tick as a watcher sees it."""

    def __init__(self, scenario: Scenario, tick: Callable[[], int], seed: int = 0) -> None:
        self.scenario, self.tick, self.rng = scenario, tick, random.Random(seed)
        self.period_s = scenario.control_period_s
        self.mode = scenario.control.mode
        self.last_future = -10

    # -- ticks -----------------------------------------------------------------------
    def _far_tick(self) -> int:
        """Far in the future (never right after the previous one) or in the past."""
        rng = self.rng
        if rng.random() < 0.5:
            tick = self.tick() + rng.randrange(10**6, 10**12)
            if abs(tick - self.last_future) <= 1:
                tick += 10
            self.last_future = tick
            return tick
        return max(-1, self.tick() - PAST_MARGIN_TICKS - rng.randrange(0, 10**4)) if rng.random() < 0.9 else -(10**9)

    def _any_tick(self) -> int:
        return self.tick() + self.rng.randrange(-3, 4)

    # -- one payload per kind ----------------------------------------------------------
    def _common(self) -> bytes | None:
        """Random bytes or a wrong shape (1 in 3 each), else None: build the right shape."""
        k = self.rng.randrange(3)
        if k == 0:
            return _bytes(self.rng)
        if k == 1:
            return msgspec.msgpack.encode(_wrong_shape(self.rng))
        return None

    def state(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng = self.rng
        spoil = rng.random() < 0.5
        tick = self._any_tick() if spoil else self._far_tick()
        t_s = tick * self.period_s
        quat = (1.0, 0.0, 0.0, 0.0)
        state = State(tick, t_s, _vec(rng, 3, spoil), _vec(rng, 3, False), quat, _vec(rng, 3, False))
        if spoil and rng.random() < 0.3:
            state = msgspec.structs.replace(state, quat_wxyz=(2.0, 0.0, 0.0, 0.0))  # not a unit quaternion
        return encode(state)

    def share(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng = self.rng
        spoil = rng.random() < 0.5
        tick = self._any_tick() if spoil else self._far_tick()
        pbar = _vec(rng, 3, False)
        if spoil:  # p-bar or p-bar-dot or yaw not finite, or p-bar far beyond any wall's transform
            which = rng.randrange(4)
            if which == 0:
                pbar = (1e9, 1e9, 1e9)
            share = Share(
                tick,
                tick * self.period_s,
                _vec(rng, 3, which == 1) if which else pbar,
                _vec(rng, 3, which == 2),
                _bad(rng) if which == 3 else 0.0,
                0.0,
            )
        else:
            share = Share(tick, tick * self.period_s, pbar, _vec(rng, 3, False), 0.1, 0.0)
        return encode(share)

    def cmd(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng = self.rng
        spoil = rng.random() < 0.5
        tick = self._any_tick() if spoil else self._far_tick()
        if rng.random() < 0.15:  # the other mode's command: never taken
            if self.mode == "torque":
                return encode(AttitudeCommand(self._any_tick(), 0.3, 0.0, 0.0, 0.0))
            return encode(TorqueCommand(self._any_tick(), 0.3, (0.0, 0.0, 0.0)))
        if self.mode == "torque":
            thrust = rng.choice((_bad(rng), -1.0, 0.0, 1e9)) if spoil else 0.3
            torque = _vec(rng, 3, spoil and rng.random() < 0.5)
            return encode(TorqueCommand(tick, thrust, tuple(x * 1e-4 for x in torque)))
        thrust = rng.choice((_bad(rng), -1.0, 0.0, 1e9)) if spoil else 0.3
        return encode(AttitudeCommand(tick, thrust, 0.0, _bad(rng) if spoil else 0.0, 0.0))

    def config(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng, sc = self.rng, self.scenario
        base = initial_config(sc)
        ids = list(sc.ids)
        k = rng.randrange(6)
        if k == 0:  # an old version, other content
            edges = tuple(EdgeWeight(e.to_id, e.from_id, e.weight) for e in base.edges)
            return encode(Config(0, edges, base.offsets))
        if k == 1:
            return encode(msgspec.structs.replace(base, version=-rng.randrange(1, 10**6)))
        version = rng.randrange(1, 10**9)  # newer, but not well formed:
        if k == 2:  # a weight that is not a finite number > 0
            e = base.edges[0]
            bad = rng.choice((*BAD_FLOATS[:3], 0.0, -1.0))
            return encode(Config(version, (EdgeWeight(e.from_id, e.to_id, bad), *base.edges[1:]), base.offsets))
        if k == 3:  # an unknown UAV, or a self loop
            uid = rng.choice(ids)
            edge = (
                EdgeWeight(uid, max(ids) + 1 + rng.randrange(100), 1.0)
                if rng.random() < 0.5
                else EdgeWeight(uid, uid, 1.0)
            )
            return encode(Config(version, (*base.edges, edge), base.offsets))
        if k == 4:  # no spanning tree, not forced
            return encode(Config(version, (), base.offsets))
        return encode(Config(version, base.edges, {}))  # offsets of no UAV

    def run(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng = self.rng  # the right key, a value that is no bool
        return msgspec.msgpack.encode({"paused": rng.choice((0, 1, "yes", None, 2.5, [True]))})

    def status(self) -> bytes:
        if (p := self._common()) is not None:
            return p
        rng = self.rng
        k = rng.randrange(3)
        if k == 0:
            return encode(Status("agent", 1, 0, 0, 0, _bad(rng), 0))
        if k == 1:
            return encode(Status("agent", 1, -rng.randrange(1, 10**9), 0, 0, 0.0, 0))
        return encode(Status(rng.choice(("", "admin", "x" * 40)), 1, 0, 0, 0, 0.0, 0))

    def edit(self) -> bytes:
        """JSON, as edit requests are: never an edit that could be accepted."""
        rng, ids = self.rng, list(self.scenario.ids)
        k = rng.randrange(8)
        if k == 0:
            return _bytes(rng)
        if k == 1:
            return msgspec.json.encode(_wrong_shape(rng))
        unknown = max(ids) + 1 + rng.randrange(1000)
        bad = rng.choice(("1e999", "-1e999", "0", "-1"))  # out of range (malformed), or refused
        huge = rng.choice(("1e999", "1e300", "-1e300"))  # an offset: malformed, or beta outside the box
        if k == 2:
            return f'{{"type":"add_edge","from_id":{rng.choice(ids)},"to_id":{unknown}}}'.encode()
        if k == 3:
            return f'{{"type":"set_weight","from_id":{ids[0]},"to_id":{ids[1]},"weight":{bad}}}'.encode()
        if k == 4:
            return (
                f'{{"type":"set_offset","offsets":{{"{ids[0]}":{{"kind":"constant","value":[{huge},0,0]}}}}}}'.encode()
            )
        if k == 5:
            return f'{{"type":"set_offset","offsets":{{}},"transition_s":{bad}}}'.encode()
        if k == 6:
            return f'{{"type":"reset","transition_s":{bad}}}'.encode()
        return b'{"type":"pause","paused":"yes"}'

    def query(self) -> bytes:
        """A ``plant/states`` query's payload (the plant reads none)."""
        return _bytes(self.rng)

    def token(self) -> str:
        """A liveliness token name under the swarm that no corral process holds."""
        rng, ids = self.rng, list(self.scenario.ids)
        unknown = max(ids) + 1 + rng.randrange(1000)
        return rng.choice(
            (
                f"alive/agent/{unknown}",
                f"alive/agent/x{rng.randrange(99)}",
                f"alive/plant/{1 + rng.randrange(9)}",
                f"wire/{unknown}/{rng.choice(ids)}",
                f"wire/{rng.choice(ids)}/{unknown}",
                f"wire/a{rng.randrange(9)}/b",
                f"alive/{rng.randrange(99)}",
            )
        )


class Fuzzer:
    """A foreign Zenoh client that puts ``per_key`` payloads on every key of the swarm: each
    UAV's state, share and cmd, the config, run and a status key; as many queries on
    config/edit and plant/states; as many liveliness tokens declared and undeclared.
    ``counts``: what went out per key (relative to the swarm); ``replies``: query answers."""

    def __init__(self, router: str, swarm: str, payloads: Payloads, per_key: int) -> None:
        self.session = zenoh.open(client_config(router))
        self.swarm, self.payloads, self.per_key = swarm, payloads, per_key
        self.counts: dict[str, int] = {}
        self.replies = {"config/edit": 0, "plant/states": 0}
        self.lock = threading.Lock()

    def _reply(self, name: str):
        def on_reply(reply) -> None:
            if reply.ok is not None:
                with self.lock:
                    self.replies[name] += 1

        return on_reply

    def run(self) -> None:
        s, swarm, p = self.session, self.swarm, self.payloads
        ids = list(p.scenario.ids)
        puts: list[tuple[str, Callable[[], bytes]]] = []
        for uid in ids:
            puts += [
                (keys.state(swarm, uid), p.state),
                (keys.share(swarm, uid), p.share),
                (keys.cmd(swarm, uid), p.cmd),
            ]
        puts += [
            (keys.config(swarm), p.config),
            (keys.run_control(swarm), p.run),
            (keys.status(swarm, "agent", ids[0]), p.status),
        ]
        # blocking, not Zenoh's default drop: under load a dropped payload would be one the
        # test counts as missing, not one a receiver took
        block = zenoh.CongestionControl.BLOCK
        publishers = [(s.declare_publisher(key, congestion_control=block), key, make) for key, make in puts]
        on_edit, on_states = self._reply("config/edit"), self._reply("plant/states")
        live = s.liveliness()
        for _ in range(self.per_key):
            for pub, _, make in publishers:
                pub.put(make())
            s.get(keys.edit(swarm), on_edit, payload=p.edit(), timeout=10.0)
            s.get(keys.plant_states(swarm), on_states, payload=p.query(), timeout=10.0)
            live.declare_token(f"{keys.prefix(swarm)}/{p.token()}").undeclare()
        for _, key, _ in publishers:
            self.counts[keys.relative(swarm, key)] = self.per_key
        for name in ("config/edit", "plant/states", "liveliness"):
            self.counts[name] = self.per_key

    def close(self) -> None:
        self.session.close()
