"""What a control law is to corral: the seam between a law and the framework that flies it.

A law is one UAV's controller. The framework (the agent process, ``corral sim``, the
plant) builds one per UAV and calls it once a tick, in the lockstep rule's order
(docs/design.md#the-lockstep-rule), from one thread:

    share_k = law.share(state_k)               # what UAV i tells its out-neighbours: its own state only
    command_k = law.command(state_k, shares)   # shares: the in-neighbours' shares of the tick, by id

**Built** by a factory ``make(scenario, index, *, rigid_body) -> Law`` for
``scenario.uav[index]`` (:mod:`corral.laws.load` finds it from ``[control] law``); a class
whose constructor has that signature is its own factory. ``rigid_body`` is False on the
ideal plant (the paper's model (1)), True on MuJoCo and a real vehicle.

**What it shares** is a :class:`corral.messages.Share`: the tick and time of the state it
answers, a value and a rate per axis and a yaw and yaw rate. The paper's law shares
p-bar, p-bar-dot (its transform (2) of beta); a law may share what its consensus needs,
and every receiver validates it as any share (finite, plausible, in order), so one that
the wire refuses is counted and dropped there, never flown.

**What it commands** is a :class:`corral.messages.TorqueCommand` (thrust and body torque) or
an :class:`corral.messages.AttitudeCommand` (thrust and attitude set-points for the
vehicle's onboard controller), as ``[control] mode`` says, stamped with the state's tick.
``shares`` holds every in-neighbour whose share of the tick came (lockstep: all of them;
realtime: the newest each, one may be missing). The law counts what it missed in
``missing_shares``.

**The configuration** changes between ticks only, by assignment: ``neighbours`` (j ->
a_ij, the in-neighbours and weights of the version in force) and ``offset`` (Delta_i, a
:mod:`corral.offsets` offset or a transition to one, sampled at the state's time).

**Time** is the plant's: every state carries its tick and simulated time ``t_s``, the only
clock a law may read. In lockstep every state is one control period after the last; in
realtime the ticks still step by one, but a state may be late, shares of a tick may be
missing or older. A law is pure: no I/O, no clocks, no threads; lockstep's ``corral up``
then flies the same floats as ``corral sim``.

**Tracking onboard** (``[control] tracking = "onboard"``) is a law's choice, not the
framework's: a law that offers it (:class:`OnboardLaw`, as the paper's does) splits
``command`` into ``reference`` on the agent and ``track`` on the vehicle; a law without it
flies tracking "agent" (its command crosses the link).

**What the framework owns**, for every law: the wire and its validation, the watchdog and
the vehicle's hold, the link-delay prediction (tracking on the agent), W-MSR's trimming
(:func:`corral.laws.base.consensus` gives a consensus law the trimmed sums), the metrics,
the verdict, recording, the dashboard and the bridges. A law that raises or returns a
command the wire refuses is counted; its UAV is held by its vehicle's watchdog.

The paper's law is :class:`corral.agents.controller.Controller`; the baseline without the
barrier transform, ``law = "linear"``, is :mod:`corral.laws.linear`; a law of your own
subclasses :class:`corral.laws.base.Law` (docs/laws.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from corral.messages import Command, ReferenceCommand, Share, State
from corral.offsets import AnyOffset
from corral.scenario import Control, Scenario
from corral.vehicle import VehicleParams


@runtime_checkable
class Law(Protocol):
    """One UAV's law, as the framework calls it (the module docstring)."""

    uav_id: int
    control_period_s: float  # the scenario's control period, s
    control: Control  # the scenario's [control] (mode, tracking, delay prediction)
    vehicle: VehicleParams  # the vehicle's parameters
    neighbours: dict[int, float]  # in-neighbour j -> a_ij, set by the framework
    # what the framework reports of the UAV (corral.laws.base.Law has them all)
    missing_shares: int  # in-neighbour shares that were not there when needed
    trimmed: dict[int, int]  # j -> values of j that W-MSR left out
    saturated_ticks: int  # ticks a bound cut the command
    governor_ticks: int  # ticks a governor shaped the command (0 for a law without one)

    @property
    def max_thrust_fraction(self) -> float:
        """The largest thrust commanded so far / the motors' total."""
        ...

    @property
    def offset(self) -> AnyOffset:
        """Delta_i, set by the framework at every configuration change."""
        ...

    @offset.setter
    def offset(self, offset: AnyOffset) -> None: ...

    def share(self, state: State) -> Share:
        """This UAV's share for ``state``'s tick (from the own state only)."""
        ...

    def command(self, state: State, shares: Mapping[int, Share]) -> Command:
        """The command answering ``state``, from the in-neighbours' ``shares`` (by id)."""
        ...


@runtime_checkable
class OnboardLaw(Law, Protocol):
    """A law that can track onboard: the agent sends a reference, the vehicle tracks it."""

    def reference(self, state: State, shares: Mapping[int, Share]) -> ReferenceCommand:
        """What the vehicle needs of the consensus for ``state`` (on the agent)."""
        ...

    def track(self, state: State, ref: ReferenceCommand) -> Command:
        """The vehicle's command for its own ``state`` from the newest ``ref`` (on the vehicle)."""
        ...

    def hold(self) -> None:
        """The vehicle holds (its watchdog): the reference stands still until it tracks again."""
        ...


def share_bounds(scenario: Scenario) -> tuple:
    """The bounds of the coordinates a scenario's law shares in, per axis: the paper's law
    shares p-bar, the transform (2) of the box's walls; every other law shares beta in metres,
    as an axis without walls (a lying agent's lies and the wire's limits follow them)."""
    return scenario.box.bounds if scenario.control.law == "paper" else (None, None, None)
