"""The in-process flight: every UAV's protocol and the plant in one process, in lockstep
(:mod:`corral.sim.runner`, ``corral sim``), and the short flights ``corral check`` makes
(:mod:`corral.sim.check`): where the governor lands the point, where the swarm lands under a
constant link delay. For ``corral sim``, ``check``, ``faults`` and the tests; no Zenoh.
"""
