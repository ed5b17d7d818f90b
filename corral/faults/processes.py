"""Process faults of a ``corral up`` run: what may be asked, and the supervisor's restart rule.

Pure (no signals, no processes): :mod:`corral.up.faults` does what this says.

A request (:class:`corral.messages.ProcessFault`, JSON on the supervisor's queryable
``fault/process``; ``corral fault`` and the dashboard send it) names an action and a target:

- actions: ``kill`` (SIGKILL), ``stop`` (SIGSTOP; with ``for_s``, SIGCONT after that long),
  ``cont`` (SIGCONT), ``restart`` (SIGTERM, SIGKILL after the grace period, then the same
  command again at once);
- targets: ``agent/<i>`` (the spelling of the liveliness tokens ``alive/<role>/<id>``; also
  ``agent-<i>``, the spelling of the run directory's files and secure mode's users),
  ``plant``, ``router``, ``recorder``, ``dashboard`` (each also as ``<role>/0`` or ``<role>-0``).

The restart rule (``corral up --restart on-failure|never``, default ``on-failure``): a
child that dies before the end is started again after a backoff of ``BACKOFF_S`` doubling
per restart up to ``BACKOFF_MAX_S``, at most ``MAX_RESTARTS`` times per process; the plant
never (it holds the physics and the clock: its death ends the run), nor a link proxy. A requested ``restart``
waits for no backoff and does not count against the limit.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from corral.messages import ProcessFault

ACTIONS = ("kill", "stop", "cont", "restart")
ROLES = ("agent", "plant", "router", "recorder", "dashboard")  # the children of corral up a fault may target
RESTARTED = ("agent", "router", "recorder", "dashboard")  # whom a death restarts (a link proxy listens
# on a port of its own choosing, which its target could not find again; the plant holds the physics)
POLICIES = ("on-failure", "never")
DEFAULT_POLICY = "on-failure"
BACKOFF_S = 0.5  # the first automatic restart waits this long after the death ...
BACKOFF_MAX_S = 8.0  # ... doubling each time, up to this
MAX_RESTARTS = 5  # automatic restarts per process; a death after the last is a failure
TARGETS_HELP = "agent/<i>, plant, router, recorder or dashboard"


class Target(NamedTuple):
    """One child of the supervisor: its role and id as ``alive/<role>/<id>`` spells them."""

    role: str
    ident: str

    def __str__(self) -> str:
        return f"{self.role}/{self.ident}"


def parse_target(text: str) -> Target:
    """The target of ``text`` (``agent/3``, ``agent-3``, ``plant``, ``router/0``, ...);
    ValueError saying what a target may be. Whether the run has it, the supervisor says."""
    role, sep, ident = text.replace("-", "/", 1).partition("/")
    if role == "supervisor":
        raise ValueError("the supervisor injects the faults: stop it with Ctrl-C or SIGTERM")
    if role not in ROLES:
        raise ValueError(f"must be {TARGETS_HELP}, got {text!r}")
    if role == "agent":
        if not sep or not ident.isdigit() or not ident.isascii():
            raise ValueError(f"an agent is agent/<i> with i a UAV id (an integer >= 0), got {text!r}")
        return Target(role, str(int(ident)))
    if sep and ident != "0":
        raise ValueError(f"there is one {role}: {role} or {role}/0, got {text!r}")
    return Target(role, "0")


def check_request(request: ProcessFault) -> Optional[str]:
    """Why ``request`` cannot be carried out whatever the run (None: it may be): an unknown
    action or target, ``for_s`` that is not a finite number > 0 or not on a ``stop``."""
    if request.action not in ACTIONS:
        return f"unknown action {request.action!r} (one of {', '.join(ACTIONS)})"
    try:
        target = parse_target(request.target)
    except ValueError as exc:
        return f"target: {exc}"
    if request.for_s is not None:
        if request.action != "stop":
            return "for_s goes with stop only"
        if not (math.isfinite(request.for_s) and request.for_s > 0.0):
            return f"for_s must be a finite number > 0, got {request.for_s!r}"
    if target.role == "plant" and request.action == "restart":
        return (
            "the plant cannot be restarted: it holds the physics and the clock, and a new plant would start "
            "the flight again from the scenario's initial state (kill ends the run)"
        )
    if target.role == "router" and request.action == "stop" and request.for_s is None:
        return "a stopped router carries no request, so no cont could reach the supervisor: give for_s (--for S)"
    if target.role == "router" and request.action == "cont":
        return "a stopped router carries no request: stop the router with for_s (--for S) instead"
    return None


def backoff_s(restarts_so_far: int) -> float:
    """How long the supervisor waits before the next automatic restart of a process that
    was restarted ``restarts_so_far`` times already, s."""
    return min(BACKOFF_S * 2.0**restarts_so_far, BACKOFF_MAX_S)


def restarts(policy: str, role: str, restarts_so_far: int) -> bool:
    """Whether a ``role`` child that died (not by the supervisor's hand) is started again."""
    return policy == "on-failure" and role in RESTARTED and restarts_so_far < MAX_RESTARTS


def how_it_ended(code: int) -> str:
    """A child's exit code as the failures and restarts say it (negative: a signal)."""
    return f"killed by signal {-code}" if code < 0 else f"exit code {code}"
