"""The fault models, pure: edge faults on the wire between agents (:mod:`corral.faults.edge`,
with each edge's delay line :mod:`corral.faults.edge_line`), link faults between a process and
its router (:mod:`corral.faults.link`), and process faults with their restart policy
(:mod:`corral.faults.processes`). The flags that set them are :mod:`corral.flags`; who
injects them, :mod:`corral.up` and :mod:`corral.net`.
"""
