"""The laws corral flies, and how a scenario names one (``[control] law``): the paper's
(:class:`corral.agents.controller.Controller`), the linear baseline without the barrier
transform (:mod:`corral.laws.linear`), and a law of your own, a subclass of
:class:`corral.laws.base.Law` found by :mod:`corral.laws.load`. What a law is to the
framework: :mod:`corral.law_interface`; a tutorial: docs/laws.md.
"""
