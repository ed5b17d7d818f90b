"""corral: a quadrotor swarm flown to consensus inside a box, as distributed software.

Every UAV's controller is its own process (:mod:`corral.agents`), talking over Eclipse Zenoh
(:mod:`corral.net`) along its communication graph's edges only; a MuJoCo plant
(:mod:`corral.plant`) closes the physical loop; a viser dashboard (:mod:`corral.dashboard`)
draws the swarm. ``corral up`` (:mod:`corral.up`) starts them all; ``corral sim``
(:mod:`corral.sim`) flies the same code in one process. The command line is
:mod:`corral.commands`. The modules directly in this package are the pure core: the wire's
contract (keys, messages, codec, validation), the scenario and configuration, the metrics
and verdicts, with the fault models (:mod:`corral.faults`) and the theory
(:mod:`corral.theory`). Layers: docs/design.md#layers.
"""
