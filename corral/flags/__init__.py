"""What the command line accepts: argparse ``type=`` callables and :class:`~corral.flags.args.BadInput`
(:mod:`corral.flags.args`), the flags several subcommands share (:mod:`corral.flags.options`:
the scenario, the swarm's Zenoh flags, clock, plant, duration), and the edge- and link-fault
flags (:mod:`corral.flags.edge_faults`, :mod:`corral.flags.link_faults`). For the subcommands
and for ``corral up``'s options.
"""
