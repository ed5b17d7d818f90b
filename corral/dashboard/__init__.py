"""The browser dashboard: a viser app of the live swarm, the box and the graph, with live
edits of topology, offsets and faults. Pure scene, panel and state code
(:mod:`corral.dashboard.state`, :mod:`corral.dashboard.panels`, :mod:`corral.dashboard.fault_panel`),
the viser app (:mod:`corral.dashboard.app`) and the Zenoh process
(:mod:`corral.dashboard.process`, ``corral dashboard``).
"""
