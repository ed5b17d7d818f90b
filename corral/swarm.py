"""One view of the swarm's formation: the offsets in force at each configuration version,
and beta = p - Delta(t) of a state. Pure: no I/O.

The plant stamps every state with the configuration version it adopted at that tick; a
version's offset transitions start at the simulation time it was adopted. Every reader
computes beta with this one class: the plant (metrics), the agent (the controller's
offset), the dashboard and ``corral plot`` (which honours the edits in a recording).
A version's adoption time is given by :meth:`SwarmView.adopt` (the plant and the agent
know it), or else taken as the time of the first state seen carrying it (the dashboard,
a recording: the plant adopted it at exactly that tick).
"""

from __future__ import annotations

from corral.config import offset_for_time
from corral.messages import Config, State
from corral.offsets import AnyOffset, offset_at

Vec3 = tuple[float, float, float]


class SwarmView:
    """Configurations by version and when each was adopted; beta of any UAV's state."""

    def __init__(self, ids: list[int], initial: Config) -> None:
        self.ids = list(ids)
        self.configs: dict[int, Config] = {initial.version: initial}
        self.adopted_at_s: dict[int, float] = {}
        self._offsets: dict[int, dict[int, AnyOffset]] = {}  # version -> id -> offset, once final

    def add_config(self, config: Config) -> None:
        self.configs[config.version] = config

    def adopt(self, version: int, t_s: float) -> None:
        """Version ``version`` came into force at simulation time ``t_s`` (the first time
        said is the one that counts)."""
        self.adopted_at_s.setdefault(version, t_s)

    def forget_adoptions(self) -> None:
        """A new run on the same keys (time went back): adoption times start again."""
        self.adopted_at_s.clear()
        self._offsets.clear()

    @property
    def newest(self) -> Config:
        return self.configs[max(self.configs)]

    def offsets(self, version: int) -> dict[int, AnyOffset]:
        """id -> offset (:mod:`corral.offsets` form) under ``version``. If that version's
        configuration has not arrived yet, the newest one below it stands in (not kept)."""
        cached = self._offsets.get(version)
        if cached is not None:
            return cached
        versions = list(self.configs)  # a copy: another thread may add a version meanwhile
        known = [v for v in versions if v <= version]
        config = self.configs[max(known) if known else min(versions)]
        start_s = self.adopted_at_s.get(version, 0.0)
        offsets = {i: offset_for_time(config.offsets.get(i), start_s) for i in self.ids}
        if config.version == version and version in self.adopted_at_s:  # final: keep it
            self._offsets[version] = offsets
        return offsets

    def offset(self, uav_id: int, version: int) -> AnyOffset:
        """UAV ``uav_id``'s offset under ``version``."""
        return self.offsets(version).get(uav_id)

    def beta(self, uav_id: int, state: State) -> Vec3:
        """beta = p - Delta(t) of ``state`` under the version it carries, m."""
        self.adopt(state.config_version, state.t_s)
        delta = offset_at(self.offset(uav_id, state.config_version), state.t_s).value
        p = state.pos_world_m
        return p[0] - delta[0], p[1] - delta[1], p[2] - delta[2]
