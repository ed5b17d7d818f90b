"""``corral faults``: sweeps of fault levels, each flown and held to the theory. Edge faults
in lockstep in this process (:mod:`corral.sweeps.edge`), link faults in a realtime ``corral
up`` per level (:mod:`corral.sweeps.link`); what a sweep varies (:mod:`corral.sweeps.levels`)
and the table both print (:mod:`corral.sweeps.table`).
"""
