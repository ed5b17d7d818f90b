"""The plants, one template: :class:`Plant` is what the ideal model (1)
(:class:`corral.plant.ideal.IdealPlant`) and MuJoCo's world
(:class:`corral.plant.mujoco_plant.MujocoPlant`) both offer, and what every flight drives
(``corral sim``, ``corral check``'s flights, the plant process); :func:`make_plant` makes
one by name. A plant of your own implements the protocol and is flown the same way.
"""

from __future__ import annotations

from typing import Protocol

from corral.messages import Command, State
from corral.scenario import Scenario
from corral.vehicle import VehicleParams

PLANTS = ("mujoco", "ideal")  # make_plant's kinds; the first is the default


class Plant(Protocol):
    """The vehicles of one scenario in one world, stepped a control period at a time."""

    params: VehicleParams  # the vehicle's parameters (:mod:`corral.vehicle`)
    tick: int  # control periods flown
    t_s: float  # simulated time, tick times the control period, s

    def states(self) -> list[State]:
        """Every UAV's state now, in scenario order."""
        ...

    def apply(self, index: int, command: Command) -> None:
        """Hold ``command`` for UAV ``index`` (scenario order) until it is replaced."""
        ...

    def step(self) -> None:
        """Advance one control period; tick += 1."""
        ...


def make_plant(scenario: Scenario, kind: str) -> Plant:
    """A plant of the given kind (one of :data:`PLANTS`) for the scenario. MuJoCo is
    imported only for its plant."""
    if kind == "ideal":
        from corral.plant.ideal import IdealPlant

        return IdealPlant(scenario)
    if kind == "mujoco":
        from corral.plant.mujoco_plant import MujocoPlant

        return MujocoPlant(scenario)
    raise ValueError(f"unknown plant {kind!r} (choose {' or '.join(PLANTS)})")
