"""corral's messages as named values, validated: what both bridges read (Foxglove's JSON
channels, :mod:`corral.foxglove.model`; ROS 2's topics, :mod:`corral.ros2.model`). A
:class:`Telemetry` of one scenario takes each message and returns its value, or None:

- ``state``, from the plant's state: tick, t_s, config_version,
  position_m, velocity_m_s, speed_m_s, beta_m (p - Delta under the configuration version
  the state carries, :class:`corral.swarm.SwarmView`), pbar and pbar_dot (the transform (2)
  of beta, as the agent computes them: equal to its share's), margin_m (beta to the nearest
  wall; null without walls), tilt_deg, yaw_rad, body_rate_rad_s;
- ``share``: the agent's share as sent (p-bar, p-bar-dot, yaw);
- ``command``: thrust_n and thrust_fraction (of the motors' total),
  the torque (torque mode) or the attitude set-points (attitude mode); tracking onboard
  (``[control] tracking = "onboard"``, the default: the agent sends sums, the vehicle makes the
  thrust) mode "reference", the sums of (3) and their weights; a law that failed (a
  :class:`corral.messages.LawFault`) mode "law_fault" and the reason;
- ``status``: the agent's status (1 Hz): the age of each
  in-neighbour's share it used, the largest, governor time, saturated ticks, counts;
- ``swarm``, once a tick whose states all came: spread_m, margin_m,
  mean_beta_m;
- ``config``: every configuration version (version 0 from the scenario).

Every message is validated first (:mod:`corral.validate`, as every receiver does): what is
refused is counted in :attr:`Telemetry.rejected` per key and reason and gives nothing; a
state of a tick already taken (a lockstep re-send) gives nothing either.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import msgspec

from corral import keys
from corral.config import initial_config
from corral.faults.edge import EVERY_EDGE
from corral.messages import (
    AttitudeCommand,
    Command,
    Config,
    LawFault,
    OffsetTransition,
    ReferenceCommand,
    Share,
    State,
    Status,
)
from corral.metrics import cos_tilt, margin, spread
from corral.offsets import CircleOffset, offset_at
from corral.rotation import euler_from_quat
from corral.scenario import Scenario
from corral.swarm import SwarmView
from corral.transform import axis_kinematics
from corral.validate import (
    IMPLAUSIBLE,
    OUT_OF_ORDER,
    Rejections,
    check_command,
    check_config,
    check_share,
    check_state,
    check_status,
    limits_of,
)
from corral.vehicle import vehicle_params

Vec3 = tuple[float, float, float]
PENDING_TICKS = 100  # ticks kept waiting for their other UAVs' states (a UAV whose states are refused)
# an edge fault's fields that are numbers
FAULT_PARAMETERS = ("delay_ms", "jitter_ms", "probability", "p_good_bad", "p_bad_good", "loss_good", "loss_bad")


def xyz(v: Any) -> dict[str, float]:
    """A vector as named fields ``x``, ``y``, ``z``."""
    return {"x": v[0], "y": v[1], "z": v[2]}


class Tick(msgspec.Struct, frozen=True):
    """Every UAV's state of one tick (scenario order), their beta, and the config in force."""

    tick: int
    t_s: float
    states: dict[int, State]
    betas_m: dict[int, Vec3]
    config: Config


class Telemetry:
    """Validates corral's messages of one scenario and turns them into the JSON values of
    the module docstring; keeps the configurations and the beta of each UAV (a SwarmView)."""

    def __init__(self, scenario: Scenario) -> None:
        self.ids = list(scenario.ids)
        self.bounds = scenario.box.bounds
        self.limits = limits_of(scenario)
        self.max_thrust_n = vehicle_params(scenario.vehicle).max_thrust_n
        self.view = SwarmView(self.ids, initial_config(scenario))
        self.rejected = Rejections()
        self._newest_tick = dict.fromkeys(self.ids, -1)
        self._pending: dict[int, dict[int, tuple[State, Vec3]]] = {}  # tick -> uid -> (state, beta)

    # -- configurations
    def initial(self) -> dict[str, Any]:
        """The ``/config`` value of version 0, the scenario's."""
        return self._config_value(self.view.configs[min(self.view.configs)], "scenario")

    def config(self, config: Config) -> Optional[dict[str, Any]]:
        """The ``/config`` value of a newer, well-formed version (then in the view), else None."""
        if (reason := check_config(config, tuple(self.ids), self.view.newest.version)) is not None:
            if self.view.configs.get(config.version) != config:  # (the same version again is no news)
                self.rejected.add(keys.CONFIG, reason)
            return None
        self.view.add_config(config)
        return self._config_value(config, "supervisor")

    @staticmethod
    def _config_value(config: Config, source: str) -> dict[str, Any]:
        b = msgspec.to_builtins
        return {
            "version": config.version,
            "source": source,
            "edges": [{"from_id": e.from_id, "to_id": e.to_id, "weight": e.weight} for e in config.edges],
            "offsets": [{"uav_id": i} | _offset_value(o) for i, o in sorted(config.offsets.items())],
            "forced": config.forced,
            "faults": [_fault_value(b(f)) for f in config.faults],
            "fault_seed": config.fault_seed,
        }

    # -- states
    def state(self, uav_id: int, state: State) -> Optional[dict[str, Any]]:
        """The ``/uav/<i>/state`` value of a valid state of a new tick, else None."""
        if uav_id not in self._newest_tick:
            return None
        if (reason := check_state(state, self.limits)) is not None:
            self.rejected.add(keys.uav(uav_id, "state"), reason)
            return None
        newest = self._newest_tick[uav_id]
        if state.tick <= newest:
            if state.tick < newest:
                self.rejected.add(keys.uav(uav_id, "state"), OUT_OF_ORDER)
            return None  # (equal: a re-send of the tick taken)
        self._newest_tick[uav_id] = state.tick
        view = self.view
        view.adopt(state.config_version, state.t_s)
        delta = offset_at(view.offset(uav_id, state.config_version), state.t_s)
        p, v = state.pos_world_m, state.vel_world_m_s
        axes = [
            axis_kinematics(p[k], v[k], delta.value[k], delta.rate[k], delta.accel[k], self.bounds[k]) for k in range(3)
        ]
        beta = (axes[0][0], axes[1][0], axes[2][0])
        self._pending.setdefault(state.tick, {})[uav_id] = (state, beta)
        if len(self._pending) > PENDING_TICKS:
            del self._pending[min(self._pending)]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt(state.quat_wxyz)))))
        return {
            "tick": state.tick,
            "t_s": state.t_s,
            "config_version": state.config_version,
            "position_m": xyz(p),
            "velocity_m_s": xyz(v),
            "speed_m_s": math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]),
            "beta_m": xyz(beta),
            "pbar": xyz([a[1] for a in axes]),
            "pbar_dot": xyz([a[2] for a in axes]),
            "tilt_deg": tilt,
            "yaw_rad": euler_from_quat(state.quat_wxyz)[2],
            "body_rate_rad_s": xyz(state.rate_body_rad_s),
        } | _margin([beta], self.bounds)

    def complete_tick(self) -> Optional[Tick]:
        """The newest tick whose states have all been taken (once), else None; older
        incomplete ticks are dropped then."""
        done = [t for t, got in self._pending.items() if len(got) == len(self.ids)]
        if not done:
            return None
        tick = max(done)
        got = self._pending[tick]
        self._pending = {t: g for t, g in self._pending.items() if t > tick}
        states = {i: got[i][0] for i in self.ids}
        first = states[self.ids[0]]
        version = first.config_version
        config = self.view.configs.get(version) or self.view.configs[max(v for v in self.view.configs if v <= version)]
        return Tick(tick, first.t_s, states, {i: got[i][1] for i in self.ids}, config)

    def swarm(self, tick: Tick) -> dict[str, Any]:
        """The ``/swarm`` value of a complete tick."""
        betas = [tick.betas_m[i] for i in self.ids]
        n = len(betas)
        return {
            "tick": tick.tick,
            "t_s": tick.t_s,
            "config_version": tick.states[self.ids[0]].config_version,
            "spread_m": spread(betas),
            "mean_beta_m": xyz([sum(b[k] for b in betas) / n for k in range(3)]),
        } | _margin(betas, self.bounds)

    # -- the agents' messages
    def share(self, uav_id: int, share: Share) -> Optional[dict[str, Any]]:
        if (reason := check_share(share, self.limits)) is not None:
            self.rejected.add(keys.uav(uav_id, "share"), reason)
            return None
        return {
            "tick": share.tick,
            "t_s": share.t_s,
            "pbar": xyz(share.pbar),
            "pbar_dot": xyz(share.pbar_dot),
            "yaw_rad": share.yaw_rad,
            "yaw_rate_rad_s": share.yaw_rate_rad_s,
        }

    def command(self, uav_id: int, command: Command) -> Optional[dict[str, Any]]:
        if (reason := check_command(command, self.limits)) is not None:
            self.rejected.add(keys.uav(uav_id, "cmd"), reason)
            return None
        if type(command) is LawFault:  # the law failed: the vehicle flies its failsafe
            return {"tick": command.tick, "mode": "law_fault", "reason": command.reason}
        if type(command) is ReferenceCommand:  # tracking onboard: the vehicle's loops make the thrust, off the wire
            return {
                "tick": command.tick,
                "mode": "reference",
                "weight": xyz(command.weight),
                "diff": xyz(command.diff),
                "diff_rate": xyz(command.diff_rate),
                "yaw_diff_rad": command.yaw_diff_rad,
            }
        out: dict[str, Any] = {
            "tick": command.tick,
            "mode": "attitude" if type(command) is AttitudeCommand else "torque",
            "thrust_n": command.thrust_n,
            "thrust_fraction": command.thrust_n / self.max_thrust_n,
        }
        if type(command) is AttitudeCommand:
            return out | {
                "roll_d_rad": command.roll_d_rad,
                "pitch_d_rad": command.pitch_d_rad,
                "yaw_d_rad": command.yaw_d_rad,
            }
        out["torque_body_n_m"] = xyz(command.torque_body_n_m)
        if command.roll_d_rad is not None:  # the set-point it carries (the watchdog's onboard step flies it)
            out |= {
                "roll_d_rad": command.roll_d_rad,
                "pitch_d_rad": command.pitch_d_rad,
                "yaw_d_rad": command.yaw_d_rad,
            }
        return out

    def status(self, status: Status) -> Optional[tuple[int, dict[str, Any]]]:
        """(UAV id, the ``/uav/<i>/status`` value) of a valid agent's status, else None."""
        if status.role != "agent":
            return None
        if status.ident not in self._newest_tick:
            self.rejected.add(keys.status_name("agent", status.ident), IMPLAUSIBLE)
            return None
        if (reason := check_status(status)) is not None:
            self.rejected.add(keys.status_name("agent", status.ident), reason)
            return None
        ages = sorted(status.share_age_s.items())
        return status.ident, {
            "t_s": status.t_s,
            "config_version": status.config_version,
            "share_age_s": [{"from_id": j, "age_s": age} for j, age in ages],
            "max_share_age_s": max((age for _, age in ages), default=0.0),
            "governor_active_s": status.governor_active_s,
            "saturated_ticks": status.saturated_ticks,
            "sent": status.sent,
            "received": status.received,
            "malformed": status.malformed,
        }


def _margin(betas: list[Vec3], bounds) -> dict[str, float]:
    """``{"margin_m": ...}``, or nothing in a box without walls."""
    m = margin(betas, bounds)
    return {} if m is None else {"margin_m": m}


def _offset_value(offset: Any) -> dict[str, Any]:
    """A configuration's offset as the flat fields of ``_OFFSET``."""
    if offset is None:
        return {"kind": "none"}
    if isinstance(offset, OffsetTransition):
        old, new = _offset_value(offset.old), _offset_value(offset.new)
        return {"kind": "transition", "duration_s": offset.duration_s, "old": old, "new": new}
    if isinstance(offset, CircleOffset):
        return {
            "kind": "circle",
            "radius_m": offset.radius,
            "rate_rad_s": offset.rate,
            "phase_rad": offset.phase,
            "center_m": xyz(offset.center),
        }
    return {"kind": "constant", "value_m": xyz(offset.value)}


def _fault_value(fault: dict[str, Any]) -> dict[str, Any]:
    """An edge fault (its ``msgspec.to_builtins`` form) as the flat fields of ``_FAULT``."""
    edge = fault["edge"]
    out: dict[str, Any] = {"kind": fault["kind"], "every_edge": edge == EVERY_EDGE, "start_s": fault["start_s"]}
    if edge != EVERY_EDGE:
        out |= {"from_id": edge[0], "to_id": edge[1]}
    if fault.get("end_s") is not None:
        out["end_s"] = fault["end_s"]
    if "points_ms" in fault:
        out["trace_points"] = len(fault["points_ms"])
    return out | {k: fault[k] for k in FAULT_PARAMETERS if k in fault}
