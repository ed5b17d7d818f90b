"""The agent: one UAV's controller. The law (:mod:`corral.agents.law`, the readable spec;
:mod:`corral.agents.controller`, the fused hot path), the governor, W-MSR's trimming, a lying
agent's shares, the per-tick protocol (:mod:`corral.agents.lockstep`, pure), the prediction,
rejoining, and the Zenoh process (:mod:`corral.agents.process`, ``corral agent``).
"""
