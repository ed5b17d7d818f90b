"""Storms of live edits: a seeded generator of the edits a user sends while a swarm flies
(graph, weights, offsets with transitions, edge faults and their clearing, pause and resume,
reset), and their replay on a running ``corral up`` at set times, each as ``corral edit``
would send it (its parser, :func:`corral.commands.edit.edit_of`), from one session.

A storm is a list of ``{"t_s": seconds after the run's start, "args": corral edit's
arguments}``, the shape of the recorded case ``tests/data/edit-storm-23.json``; a ``pause``
is followed by a ``resume`` ``resume_after_s`` later (the case lists only the pauses)."""

from __future__ import annotations

import random
import threading
import time
from dataclasses import dataclass, field

import zenoh

from corral.commands import cli
from corral.commands.edit import edit_of
from corral.messages import Edit
from corral.net.edits import request_edit
from corral.net.session import client_config


def generate(seed: int, ids: list[int], *, n: int = 60, over_s: float = 60.0, start_s: float = 6.0) -> list[dict]:
    """``n`` random edits of the kinds the recorded case holds, in about its proportions,
    spread over ``over_s`` seconds from ``start_s``: a user clicking through the panels."""
    rng = random.Random(seed)
    times = sorted(start_s + rng.uniform(0.0, over_s - start_s - 2.0) for _ in range(n))
    out = []
    for t in times:
        j, i = rng.sample(ids, 2)
        kind = rng.choices(
            ["fault", "offset", "add-edge", "set-weight", "pause", "remove-edge", "reset"], [13, 10, 9, 9, 6, 5, 4]
        )[0]
        if kind == "fault":
            if rng.random() < 0.5:
                args = ["fault", "--clear"]
            else:
                args = [
                    "fault",
                    "--edge-delay-ms",
                    str(rng.randint(20, 600)),
                    "--edge-loss",
                    f"{rng.uniform(0, 0.5):.2f}",
                ]
        elif kind == "offset":
            value = [f"{rng.uniform(-1.5, 1.5):.2f}", f"{rng.uniform(-1.5, 1.5):.2f}", f"{rng.uniform(-0.5, 0.7):.2f}"]
            args = ["offset", str(i), "--constant", *value, "--transition", f"{rng.uniform(0.5, 3.0):.1f}"]
        elif kind == "add-edge":
            args = ["add-edge", str(j), str(i), "--weight", f"{rng.uniform(0.5, 3.0):.2f}"]
        elif kind == "set-weight":
            args = ["set-weight", str(j), str(i), f"{rng.uniform(0.5, 5.0):.2f}"]
        elif kind == "remove-edge":
            args = ["remove-edge", str(j), str(i)]
        else:
            args = [kind]
        out.append({"t_s": round(t, 2), "args": args})
    return out


def edit_from(args: list[str]) -> Edit:
    """The :class:`corral.messages.Edit` that ``corral edit --run-dir D *args`` sends."""
    return edit_of(cli.parser().parse_args(["edit", "--run-dir", ".", *args]))


@dataclass
class Replay:
    """The answers of a storm's replay: (t_s sent, args, "accepted: ..." or "refused: ...")."""

    answers: list[tuple[float, list[str], str]] = field(default_factory=list)

    def refused(self) -> list[tuple[float, list[str], str]]:
        return [a for a in self.answers if a[2].startswith("refused")]

    def unanswered(self) -> list[tuple[float, list[str], str]]:
        return [a for a in self.answers if a[2] == "no answer"]


def replay(router: str, swarm: str, storm: list[dict], *, t0: float, resume_after_s: float = 0.7) -> Replay:
    """Send every edit of ``storm`` at ``t0 + t_s`` (``time.monotonic()``'s clock), a
    ``resume`` ``resume_after_s`` after each ``pause``; every answer, in order. Paced on an
    Event's timeout: the times are the test's input, nothing waits on them for a result."""
    plan = []
    for e in storm:
        plan.append((e["t_s"], e["args"]))
        if e["args"] == ["pause"]:
            plan.append((e["t_s"] + resume_after_s, ["resume"]))
    plan.sort(key=lambda p: p[0])
    out = Replay()
    pace = threading.Event()
    with zenoh.open(client_config(router)) as session:
        for t_s, args in plan:
            pace.wait(max(0.0, t0 + t_s - time.monotonic()))
            edit = edit_from(args)
            reply = request_edit(session, swarm, edit)
            if reply is None:
                answer = "no answer"
            else:  # (as corral edit prints it)
                answer = ("accepted: " if reply.accepted else "refused: ") + reply.reason
            out.answers.append((t_s, args, answer))
    return out


def fly_in_lockstep(scenario, storm: list[dict], *, duration_s: float, shift_s: float = 1.0):
    """``storm`` flown in one process (``corral sim``'s lockstep swarm on MuJoCo), each edit
    applied as the supervisor applies it (:func:`corral.config.apply_edit`, the plant's
    positions and time) at ``t_s - shift_s`` of simulated time (a realtime run's plant starts
    about a second after ``corral up``); pauses change nothing in lockstep and are skipped.
    Returns (the run's summary, every answer). Kinder than a realtime run: no latency."""
    import msgspec

    from corral.config import Refused, apply_edit, initial_config, lengthened, paced_note
    from corral.sim.runner import LockstepSim

    sim = LockstepSim(scenario)
    config = initial_config(scenario)
    pending = [(e["t_s"] - shift_s, e["args"]) for e in storm if e["args"] != ["pause"]]
    n_ticks = round(duration_s / scenario.control_period_s)
    out = Replay()
    for tick in range(n_ticks + 1):
        states = sim.observe()
        t_s = states[0].t_s
        while pending and pending[0][0] <= t_s:
            _, args = pending.pop(0)
            positions = {uid: s.pos_world_m for uid, s in zip(scenario.ids, states)}
            edit = edit_from(args)
            try:
                new = apply_edit(config, edit, scenario=scenario, positions_m=positions, t_s=t_s)
            except Refused as exc:
                out.answers.append((t_s, args, f"refused: {exc}"))
                continue
            out.answers.append(
                (t_s, args, f"accepted: version {new.version}{paced_note(lengthened(edit, config, new))}")
            )
            config = new
            sim.clock.on_config(new)
            for agent in sim.agents:
                agent.on_config(new)
        version = sim.clock.adopt_newest(t_s)
        states = [msgspec.structs.replace(s, config_version=version) for s in states]
        if tick == n_ticks:
            break
        sim.tick(tick, states)
        sim.step()
    return sim.summary(n_ticks=n_ticks, wall_s=1.0), out
