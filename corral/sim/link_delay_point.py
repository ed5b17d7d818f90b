"""Where the swarm lands under a constant link delay: ``corral check --link-delay-ms``'s point.

With ``[control] tracking = "onboard"`` a constant delay of d ticks each way on agent i's link
(``--link-delay-ms`` on every agent, as ``corral up`` puts it) delays no loop: the vehicle takes
its own terms of (3) from its own state. It delays the neighbours' terms, which then move the
consensus point as edge delays do (:mod:`corral.theory.delay`), and it holds each vehicle for
its first round trip. This flies exactly that, in one process, tick by tick:

- agent i has its UAV's state of tick k at tick k + d_i, and answers it at once;
- its share of tick k reaches agent i' at tick k + 2 d_i + d_i' (up its own link, down the
  other's), so the reference that answers state k holds each neighbour j's newest share by
  then, of tick k - 2 d_j - 1 (a message that takes exactly d ticks arrives just after the
  tick it was due at: the agent answers a hair later than its state came);
- that reference reaches the vehicle at tick k + 2 d_i, which flies it from the next tick
  (tick k + 2 d_i + 1) and the newest one every tick after;
- before its first reference the vehicle holds where it started (the watchdog's ``waiting``
  step, :func:`corral.plant.clock.failsafe`).

The same Controller code as the processes, on the same plant (MuJoCo by default), so the
landing point is the realtime run's to what the wall clock adds: the processing of each hop
(a millisecond), the plant's tick against the wall. Under jitter or loss the delays are not
constant and no point is predicted. Deterministic: no clock, no wire.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import NamedTuple, Optional

from corral.laws.load import make_law
from corral.messages import ReferenceCommand
from corral.plant.clock import failsafe, hold_point
from corral.scenario import Scenario


class LinkDelayPoint(NamedTuple):
    """What the flight under the link delays found."""

    delay_ticks: dict[int, int]  # UAV id -> its agent's link delay each way, ticks
    landed_beta_m: tuple[float, float, float]  # the mean beta at the end
    spread_m: float  # the largest pairwise distance of the betas at the end
    flown_s: float


def delay_ticks_of(delay_ms: float, period_s: float) -> int:
    """A link delay in whole ticks (the nearest)."""
    return max(0, round(delay_ms / 1e3 / period_s))


def fly(
    scenario: Scenario, delays_ms: Mapping[int, float], duration_s: float, *, plant: str = "mujoco"
) -> LinkDelayPoint:
    """Fly ``scenario`` (tracking onboard) for ``duration_s`` with ``delays_ms`` each way on
    the agents' links (UAV id -> ms; 0 where missing; module docstring); returns where it ended."""
    from corral.plant.plants import make_plant
    from corral.sim.runner import trackers_of

    if scenario.control.tracking != "onboard":
        raise ValueError("the link-delay point is predicted for tracking onboard only")
    period = scenario.control_period_s
    ids = scenario.ids
    d = {uid: delay_ticks_of(delays_ms.get(uid, 0.0), period) for uid in ids}
    body = make_plant(scenario, plant)
    agents = {uid: make_law(scenario, k, rigid_body=plant != "ideal") for k, uid in enumerate(ids)}
    vehicles = trackers_of(scenario, rigid_body=plant != "ideal")
    hover_n = body.params.hover_thrust_n
    longest = max(d.values(), default=0)
    keep = 3 * longest + 3  # ticks of states and shares kept: the oldest used is 3 d + 1 ticks old
    states: deque = deque(maxlen=keep)  # per tick, every UAV's state, newest last
    shares: deque = deque(maxlen=keep)  # per tick, uid -> its share
    in_flight: dict[int, deque] = {uid: deque() for uid in ids}  # references on their way down: (due tick, ref)
    flying: dict[int, Optional[ReferenceCommand]] = dict.fromkeys(ids)
    starts: Optional[list] = None
    n_ticks = round(duration_s / period)
    for tick in range(n_ticks):
        now = body.states()
        if starts is None:
            starts = [hold_point(s.pos_world_m, scenario.box.bounds) for s in now]
        states.append(now)
        shares.append({uid: agents[uid].share(s) for uid, s in zip(ids, now)})
        for index, uid in enumerate(ids):
            k = tick - d[uid]  # the state agent uid has now, answered at once
            if k < 0:
                continue
            agent = agents[uid]
            heard = {}
            for j in agent.neighbours:
                at = k - 2 * d[j] - 1  # j's newest share by then (up j's link, down this one's)
                if at >= 0:
                    heard[j] = shares[at - tick - 1][j]
            in_flight[uid].append((k + 2 * d[uid] + 1, agent.reference(states[-1 - d[uid]][index], heard)))
        for index, (uid, state) in enumerate(zip(ids, now)):
            line = in_flight[uid]
            while line and line[0][0] <= tick:
                flying[uid] = line.popleft()[1]
            ref = flying[uid]
            command = failsafe(state, hover_n, starts[index]) if ref is None else vehicles[uid].track(state, ref)
            body.apply(index, command)
        body.step()
    end = body.states()
    betas = [vehicles[u].observe(s).beta for u, s in zip(ids, end)]
    mean = tuple(sum(b[a] for b in betas) / len(betas) for a in range(3))
    spread = max((math.dist(p, q) for p in betas for q in betas), default=0.0)
    return LinkDelayPoint(d, mean, spread, n_ticks * period)  # type: ignore[arg-type]
