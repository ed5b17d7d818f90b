"""``corral compare``: laws side by side. Every law flies every scenario (files and random
ones) in lockstep on the shipped vehicle under the same faults (:mod:`corral.compare.flights`),
and the table, the verdict and the figure of the minimum margins say how each did
(:mod:`corral.compare.report`). For a user who wants to know whether a law of their own
keeps the box as the paper's does.
"""
