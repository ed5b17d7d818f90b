"""``corral up`` and what it owns: the supervisor (:mod:`corral.up.process`: the configuration
authority, the run's life), its children (:mod:`corral.up.children`), the lifeline that ends
them with it, the run dir's lock and ``run.json`` (:mod:`corral.up.run_dir`, one typed
:class:`~corral.up.run_dir.RunFile` that ``corral edit``, ``fault`` and ``link`` read),
process faults and restarts (:mod:`corral.up.faults`), the link-fault proxies, the bridges'
children, and the same swarm as a docker-compose file (:mod:`corral.up.compose`).
"""
