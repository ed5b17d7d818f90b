"""The theory corral holds its flights to, pure: the predicted consensus point
(:mod:`corral.theory.prediction`), the graph's robustness for W-MSR
(:mod:`corral.theory.robustness`), the vehicle's envelope and the start's feasibility
(:mod:`corral.theory.envelope`, :mod:`corral.theory.feasibility`), the delayed invariant
(:mod:`corral.theory.delay`) and the position loop's delay margin
(:mod:`corral.theory.delay_margin`). ``corral check`` reports them; the tests and the verdicts
compare runs with them (docs/theory.md).
"""
