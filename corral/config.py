"""The live configuration of a swarm (graph, offsets), its edits, and their validation.

The supervisor is the single writer: it starts from the scenario (version 0), answers
edit requests by checking them here, and publishes every accepted version on ``config``.
Pure: no I/O.

An edit is refused, with the reason, when
- it names an unknown UAV, a self loop, an edge that does (add) or does not (remove,
  weight) exist, or a weight that is not a finite number > 0;
- it would leave the graph without a directed spanning tree, unless ``force`` is set;
- with ``[resilience] f`` >= 1, it removes edges and lowers the graph's robustness below
  2f+1, the W-MSR guarantee (:mod:`corral.theory.robustness`), unless ``force`` is set; above
  :data:`corral.theory.robustness.EXACT_MAX_UAVS` UAVs, only where the upper bound drops below it;
- it would put some UAV's beta = p - Delta outside the box: the new offset is checked
  against the UAV's current position over a whole period of the new offset;
- it sets edge faults (:mod:`corral.faults.edge`) on an edge not in the graph, or with a
  parameter out of range. Faults never change the graph, so they need no spanning-tree check;
- it makes an agent lie (:class:`corral.messages.Lie`, an adversary as in a scenario's
  ``[[adversary]]``) where the liars it leaves are not tolerated, unless ``force`` is set:
  with ``f`` = 0 (the paper's law trims nothing) always; with f >= 1 unless the graph is
  (2f+1)-robust and no UAV hears more than f liars (the f-local model), or it is
  (f+1, f+1)-robust and there are at most f liars in all (the f-total model); and a graph
  edit after which the liars in force would no longer be tolerated, unless ``force`` is set.
  A lie that would leave no normal UAV is refused even with ``force``. A live lie starts at
  the tick its version is adopted: its ``start_s`` is the edit's time (or a later one asked).
An accepted offset change (and a reset's) takes effect through a quintic transition
(:mod:`corral.offsets`) from the offset in force, as it moves then (a transition still
under way included: the offset never jumps), to the new one. It starts ``START_LEAD_S`` after
the simulation time the supervisor last heard from the plant, the same absolute time for
every reader, and takes ``transition_s`` seconds or, where the vehicle could not follow that,
the shortest time it can (:mod:`corral.transition_pace`; the reply says so). An offset
whose own motion is too fast for the vehicle (a circle turning too quickly) is refused with
the figures. Transitions carried into later versions keep their start: a later edit of
anything else never restarts them.
"""

from __future__ import annotations

import math
from typing import Optional

import msgspec

from corral import graph as g
from corral.faults.edge import describe, first_problem
from corral.messages import (
    MAX_TRANSITION_DEPTH,
    AddEdge,
    Config,
    ConfigOffset,
    EdgeWeight,
    Edit,
    Honest,
    Lie,
    OffsetTransition,
    Pause,
    RemoveEdge,
    Reset,
    SetEdges,
    SetFaults,
    SetOffset,
    SetWeight,
)
from corral.offsets import AnyOffset, CircleOffset, Offset, Transition, offset_at
from corral.scenario import Adversary, Box, Scenario, adversary_problems
from corral.theory import robustness as rb
from corral.theory.envelope import envelope
from corral.transition_pace import Budget, TooFast, budget_of, paced_duration_s
from corral.vehicle import vehicle_params

Vec3 = tuple[float, float, float]
# A transition starts this long after the simulation time the supervisor last heard from the
# plant, so that the version carrying it is in force at every reader before it moves (adopted
# later, the offset would jump to the blend's value then: s(u) of the move, tiny for small u)
START_LEAD_S = 0.1


class Refused(ValueError):
    """An edit that cannot be accepted; the message is the reason."""


def initial_config(scenario: Scenario) -> Config:
    return Config(
        version=0,
        edges=tuple(EdgeWeight(e.from_, e.to, e.weight) for e in scenario.edge),
        offsets={u.id: u.offset for u in scenario.uav},
        faults=tuple(scenario.fault),
        fault_seed=scenario.fault_seed,
        adversaries=tuple(scenario.adversary),
    )


def offset_for_time(offset: ConfigOffset, adopted_at_s: float) -> AnyOffset:
    """The :mod:`corral.offsets` form of a config offset adopted at ``adopted_at_s`` (where a
    transition starts that has no ``start_s`` of its own)."""
    if isinstance(offset, OffsetTransition):
        start = adopted_at_s if offset.start_s is None else offset.start_s
        return Transition(offset_for_time(offset.old, adopted_at_s), offset.new, start, offset.duration_s)
    return offset


def in_force(offset: ConfigOffset, t_s: float) -> ConfigOffset:
    """``offset`` as it stands at ``t_s``: transitions over by then are their new offset; one
    under way stays, with what it blends from likewise trimmed (so chains stay short)."""
    if isinstance(offset, OffsetTransition) and offset.start_s is not None:
        if t_s >= offset.start_s + offset.duration_s:
            return offset.new
        return msgspec.structs.replace(offset, old=in_force(offset.old, t_s))
    return offset


def _transition(
    uid: int, was: ConfigOffset, new: Optional[Offset], asked_s: float, t_s: float, scenario: Scenario
) -> ConfigOffset:
    """UAV ``uid``'s move from the offset in force ``was`` to ``new``, from ``START_LEAD_S``
    after ``t_s``, paced for the vehicle (:mod:`corral.transition_pace`; :class:`Refused` where
    it cannot be)."""
    was, start = in_force(was, t_s), t_s + START_LEAD_S
    if was == new:  # (a reset of a UAV already there: nothing moves, nothing nests)
        return was
    if _depth(was) >= MAX_TRANSITION_DEPTH - 1:
        raise Refused(f"UAV {uid}: {MAX_TRANSITION_DEPTH - 1} offset moves are under way already: wait for one to end")
    try:
        duration = paced_duration_s(offset_for_time(was, t_s), new, start, asked_s, _budget(scenario))
    except TooFast as exc:
        raise Refused(f"UAV {uid}: {exc}") from None
    return OffsetTransition(was, new, duration, start_s=start)


def _depth(offset: ConfigOffset) -> int:
    return 1 + _depth(offset.old) if isinstance(offset, OffsetTransition) else 0


def _budget(scenario: Scenario) -> Budget:
    return budget_of(envelope(vehicle_params(scenario.vehicle), scenario.control))


def lengthened(edit: Edit, before: Config, after: Config) -> dict[int, float]:
    """UAV id -> the length ``edit``'s transition was given (``before`` -> ``after``), where
    :func:`apply_edit` made it longer than asked: the vehicle could not follow the move faster."""
    if not isinstance(edit, (SetOffset, Reset)):
        return {}
    return {
        uid: offset.duration_s
        for uid, offset in after.offsets.items()
        if isinstance(offset, OffsetTransition)
        and offset != before.offsets.get(uid)
        and offset.duration_s > edit.transition_s * (1.0 + 1e-9)
    }


def paced_note(paced: dict[int, float]) -> str:
    """The words an accepted edit's reply adds for :func:`lengthened` transitions ("" for none)."""
    if not paced:
        return ""
    each = ", ".join(f"UAV {uid}'s in {duration:.2f} s" for uid, duration in sorted(paced.items()))
    return f" (the transition{'s' if len(paced) > 1 else ''} paced for the vehicle: {each})"


def apply_edit(config: Config, edit: Edit, *, scenario: Scenario, positions_m: dict[int, Vec3], t_s: float) -> Config:
    """The next version after ``edit``, or raise :class:`Refused` with the reason.

    ``positions_m`` are the UAVs' current positions and ``t_s`` the current simulation
    time (for the box check of offset edits, and the start of a live lie). :class:`Reset`
    goes back to the scenario's graph, edge faults and liars and, through a transition, its
    offsets. :class:`Pause` is not a configuration
    change (the supervisor sends it to the plant) and is refused here.
    """
    known = set(scenario.ids)
    if not isinstance(edit, (AddEdge, RemoveEdge, SetWeight, SetEdges, SetOffset)):
        return _whole_edit(config, edit, scenario=scenario, known=known, t_s=t_s)
    edges = {(e.from_id, e.to_id): e.weight for e in config.edges}
    offsets = dict(config.offsets)
    match edit:
        case AddEdge(from_id=j, to_id=i, weight=w):
            _check_pair(j, i, known)
            if (j, i) in edges:
                raise Refused(f"edge {j} -> {i} exists already")
            _check_weight(w)
            edges[j, i] = w
        case RemoveEdge(from_id=j, to_id=i):
            _check_pair(j, i, known)
            _check_exists(j, i, edges)
            del edges[j, i]
        case SetWeight(from_id=j, to_id=i, weight=w):
            _check_pair(j, i, known)
            _check_exists(j, i, edges)
            _check_weight(w)
            edges[j, i] = w
        case SetEdges():
            edges = {}
            for e in edit.edges:
                _check_pair(e.from_id, e.to_id, known)
                _check_weight(e.weight)
                edges[e.from_id, e.to_id] = e.weight
        case SetOffset():
            check_offset_edit(edit, known)
            for uid, new in edit.offsets.items():
                _check_offset_in_box(uid, new, scenario.box, positions_m[uid], t_s)
                offsets[uid] = _transition(uid, offsets.get(uid), new, edit.transition_s, t_s, scenario)
    has_tree = _check_new_graph(config, edit, scenario, edges)
    return Config(
        version=config.version + 1,
        edges=tuple(EdgeWeight(j, i, w) for (j, i), w in edges.items()),
        offsets=offsets,
        forced=not has_tree,
        faults=config.faults,
        fault_seed=config.fault_seed,
        adversaries=config.adversaries,
    )


def _whole_edit(config: Config, edit: Edit, *, scenario: Scenario, known: set[int], t_s: float) -> Config:
    """The next version after an edit that replaces a part of the configuration whole (a
    reset, the edge faults, a liar), or raise :class:`Refused` (pause, an unknown edit)."""
    match edit:
        case Reset():
            _check_transition(edit.transition_s)
            start = initial_config(scenario)
            return Config(
                version=config.version + 1,
                edges=start.edges,
                offsets={
                    uid: _transition(
                        uid, config.offsets.get(uid), start.offsets.get(uid), edit.transition_s, t_s, scenario
                    )
                    for uid in scenario.ids
                },
                faults=start.faults,
                fault_seed=config.fault_seed,
                adversaries=start.adversaries,
            )
        case SetFaults():
            check_faults_edit(edit, {(e.from_id, e.to_id) for e in config.edges})
            return msgspec.structs.replace(config, version=config.version + 1, faults=tuple(edit.faults))
        case Lie(adversary=adv):
            for name, reason in adversary_problems(adv, known):
                raise Refused(f"adversary {name}: {reason}")
            adv = msgspec.structs.replace(adv, start_s=max(adv.start_s, t_s))  # (from now, or later if asked)
            liars = tuple(a for a in config.adversaries if a.id != adv.id) + (adv,)
            if len(liars) == len(known):
                raise Refused("every UAV would lie: no normal UAV would be left to agree (even with force)")
            if not edit.force:
                why = untolerated_liars(scenario, config.edges, liars)
                if why is not None:
                    raise _refused(scenario, liars, why)
            return msgspec.structs.replace(config, version=config.version + 1, adversaries=liars)
        case Honest(uav_id=uid):
            if uid not in known:
                raise Refused(f"unknown UAV id {uid}")
            if all(a.id != uid for a in config.adversaries):
                raise Refused(f"UAV {uid}'s agent is not lying")
            liars = tuple(a for a in config.adversaries if a.id != uid)
            return msgspec.structs.replace(config, version=config.version + 1, adversaries=liars)
        case Pause():
            raise Refused("pause is not a configuration edit")
        case _:
            raise Refused(f"unknown edit {type(edit).__name__}")


def _check_new_graph(config: Config, edit: Edit, scenario: Scenario, edges: dict[tuple[int, int], float]) -> bool:
    """Raise :class:`Refused` unless ``edges`` (after ``edit``) keep a directed spanning tree,
    the robustness W-MSR needs and the liars in force tolerated (``force`` skips each);
    whether the new graph has a spanning tree."""
    graph = g.Graph.of(scenario.ids, [(j, i, w) for (j, i), w in edges.items()])
    has_tree = g.has_spanning_tree(graph)
    if not has_tree and not edit.force:
        raise Refused(
            "the graph would have no directed spanning tree, so consensus would be impossible (force to apply anyway)"
        )
    if scenario.resilience.f > 0 and not edit.force and isinstance(edit, (RemoveEdge, SetEdges)):
        before = g.Graph.of(scenario.ids, [(e.from_id, e.to_id, e.weight) for e in config.edges])
        _check_robustness(before, graph, scenario.resilience.f)
    if config.adversaries and not edit.force:  # the liars in force, on the new graph
        new_edges = tuple(EdgeWeight(j, i, w) for (j, i), w in edges.items())
        why = untolerated_liars(scenario, new_edges, config.adversaries)
        if why is not None and untolerated_liars(scenario, config.edges, config.adversaries) is None:
            raise _refused(scenario, config.adversaries, why, after_edit=True)
    return has_tree


def untolerated_liars(
    scenario: Scenario,
    edges: tuple[EdgeWeight, ...],
    liars: tuple[Adversary, ...],
    tolerance: Optional[rb.Tolerance] = None,
) -> Optional[str]:
    """Why the liars ``liars`` (adversaries: their ``id``) on the graph ``edges`` are not
    tolerated by ``[resilience] f`` (module docstring), or None where they are; the reason
    names the model that fails and why. ``tolerance``: the graph's, if the caller has it
    (:func:`corral.theory.robustness.tolerance`, the dear part)."""
    if not liars:
        return None
    f = scenario.resilience.f
    if f == 0:
        return "with [resilience] f = 0 the paper's law trims nothing"
    ids = {a.id for a in liars}
    graph = g.Graph.of(scenario.ids, [(e.from_id, e.to_id, e.weight) for e in edges])
    t = tolerance if tolerance is not None else rb.tolerance(graph, f)
    hears = rb.in_neighbours(graph)
    most, at = max(((len(hears[i] & ids), i) for i in scenario.ids if i not in ids), default=(0, None))
    if (t.local_ok is True and most <= f) or (t.total_ok is True and len(ids) <= f):
        return None
    why = []
    if t.local_ok is not True:
        why.append(f"the graph is {'not shown to be' if t.local_ok is None else 'not'} {2 * f + 1}-robust (2f+1)")
    elif most > f:
        why.append(f"UAV {at} would hear {most} liars, more than f = {f}")
    if len(ids) > f:
        why.append(f"{len(ids)} liars are more than f = {f} in all")
    elif t.total_ok is not True:
        why.append(f"the graph is {'not shown to be' if t.total_ok is None else 'not'} ({f + 1}, {f + 1})-robust")
    return "; ".join(why)


def _refused(scenario: Scenario, liars: tuple[Adversary, ...], why: str, *, after_edit: bool = False) -> Refused:
    """The refusal naming the liars and ``why`` they are not tolerated."""
    ids = sorted(a.id for a in liars)
    who = f"UAV{'s' if len(ids) > 1 else ''} {', '.join(map(str, ids))} lying"
    if scenario.resilience.f == 0:
        return Refused(f"{who} would steer the swarm: {why} (force to apply anyway)")
    then = " after this edit" if after_edit else ""
    return Refused(f"{who} would not be tolerated{then}: {why} (force to apply anyway)")


def _check_robustness(before: g.Graph, after: g.Graph, f: int) -> None:
    """Refuse an edit that lowers robustness below 2f+1 (only a drop: an edit of a graph
    already below that does not lower it further is let through, as the scenario was)."""
    need = 2 * f + 1
    if len(after.ids) > rb.EXACT_MAX_UAVS:
        bound = rb.upper_bound(after)
        if bound < need and bound < rb.upper_bound(before):
            raise Refused(
                f"the graph would be at most {bound}-robust, below 2f+1 = {need} for [resilience] f = {f}: "
                "W-MSR could be steered by f liars (force to apply anyway)"
            )
        return
    now = rb.robustness(after)
    if now.r >= need or now.r >= rb.robustness(before).r:
        return
    assert now.witness is not None
    raise Refused(
        f"the graph would be {now.r}-robust, below 2f+1 = {need} for [resilience] f = {f}: neither of "
        f"{rb.describe(now.witness)} would be {need}-reachable, so W-MSR could be steered by f liars "
        "(force to apply anyway)"
    )


def check_faults_edit(edit: SetFaults, edges: set[tuple[int, int]]) -> None:
    """Faults for edges of the graph in force, with valid parameters (else :class:`Refused`)."""
    bad = first_problem(edit.faults, edges)
    if bad is not None:
        k, field, reason = bad
        raise Refused(f"fault {k} ({describe(edit.faults[k])}): {field}: {reason}")


def check_offset_edit(edit: SetOffset, known: set[int]) -> None:
    """What a :class:`SetOffset` must be before anything is looked up for it: UAVs of the
    scenario, finite numbers, a transition of finite positive length (else :class:`Refused`)."""
    _check_transition(edit.transition_s)
    for uid, new in edit.offsets.items():
        if uid not in known:
            raise Refused(f"unknown UAV id {uid}")
        if isinstance(new, CircleOffset):
            numbers = (*new.center, new.radius, new.rate, new.phase)
        else:
            numbers = () if new is None else new.value
        if not all(map(math.isfinite, numbers)):
            raise Refused(f"UAV {uid}: offset is not finite")


def _check_transition(transition_s: float) -> None:
    if not (math.isfinite(transition_s) and transition_s > 0.0):
        raise Refused(f"transition_s must be a finite number > 0, got {transition_s}")


def _check_pair(from_id: int, to_id: int, known: set[int]) -> None:
    for uid in (from_id, to_id):
        if uid not in known:
            raise Refused(f"unknown UAV id {uid}")
    if from_id == to_id:
        raise Refused(f"self loop on UAV {to_id}")


def _check_exists(from_id: int, to_id: int, edges: dict[tuple[int, int], float]) -> None:
    if (from_id, to_id) not in edges:
        raise Refused(f"there is no edge {from_id} -> {to_id}")


def _check_weight(weight: float) -> None:
    if not (math.isfinite(weight) and weight > 0.0):
        raise Refused(f"weight must be a finite number > 0, got {weight}")


def _check_offset_in_box(uid: int, offset: Optional[Offset], box: Box, position_m: Vec3, t_s: float) -> None:
    """Refuse an offset that, held against the current position, leaves beta outside the box."""
    if isinstance(offset, CircleOffset):
        if not (math.isfinite(offset.radius) and offset.radius > 0.0):
            raise Refused(f"UAV {uid}: radius must be a finite number > 0")
        if offset.rate != 0.0:  # every phase comes round: check the whole circle
            times = [t_s + 2.0 * math.pi * k / (64 * abs(offset.rate)) for k in range(64)]
        else:
            times = [t_s]
    else:
        times = [t_s]
    for t in times:
        delta = offset_at(offset, t).value
        for axis, name in enumerate("xyz"):
            bounds = box.axis(axis)
            beta = position_m[axis] - delta[axis]
            if not math.isfinite(beta):
                raise Refused(f"UAV {uid}: offset is not finite")
            if bounds is not None and not bounds[0] < beta < bounds[1]:
                raise Refused(
                    f"UAV {uid}: the new offset would put beta_{name} = {beta:.3f} m outside the box "
                    f"({bounds[0]}, {bounds[1]})"
                )


def neighbours_of(config: Config, uav_id: int) -> dict[int, float]:
    """{j: a_ij} of UAV ``uav_id`` under ``config``."""
    return {e.from_id: e.weight for e in config.edges if e.to_id == uav_id}
