"""Which UAVs a plant shard flies: contiguous ranges of the scenario's UAVs, as equal as can be.

``corral up --plant-shards K`` runs K plant processes; shard 0 (the lead) keeps the clock, the
metrics and everything the single plant answers, the others fly their range on its ticks
(:mod:`corral.plant.process`). There is no contact between UAVs, so a UAV's physics does not
depend on which shard flies it.
"""

from __future__ import annotations


def shard_range(n_uav: int, shard: int, shards: int) -> range:
    """The scenario indices of the UAVs shard ``shard`` of ``shards`` flies (sizes differ by at
    most one; the first shards take the smaller share)."""
    if not 1 <= shards <= n_uav:
        raise ValueError(f"{shards} plant shards for {n_uav} UAVs: between 1 and {n_uav}")
    if not 0 <= shard < shards:
        raise ValueError(f"shard {shard} of {shards}: between 0 and {shards - 1}")
    return range(shard * n_uav // shards, (shard + 1) * n_uav // shards)
