"""What corral's messages become on Foxglove's channels with named fields: topics and JSON
schemas. Pure (no foxglove, no zenoh): the export of a recording
(:mod:`corral.foxglove.export`) and the live bridge (:mod:`corral.foxglove.process`) both feed a
:class:`corral.telemetry.Telemetry` and log what it returns, JSON-encoded (message encoding ``json``) under
the JSON schema of its topic here (schema encoding ``jsonschema``), so that Foxglove's Plot
panel plots any field by name (``/uav/1/state.beta_m.x``). The topics:

- ``/uav/<i>/state``  ``corral.UavState``, from the plant's state: tick, t_s, config_version,
  position_m, velocity_m_s, speed_m_s, beta_m (p - Delta under the configuration version
  the state carries, :class:`corral.swarm.SwarmView`), pbar and pbar_dot (the transform (2)
  of beta, as the agent computes them: equal to its share's), margin_m (beta to the nearest
  wall; null without walls), tilt_deg, yaw_rad, body_rate_rad_s;
- ``/uav/<i>/share``  ``corral.Share``: the agent's share as sent (p-bar, p-bar-dot, yaw);
- ``/uav/<i>/cmd``  ``corral.Command``: thrust_n and thrust_fraction (of the motors' total),
  the torque (torque mode) or the attitude set-points (attitude mode); tracking onboard
  (``[control] tracking = "onboard"``, the default: the agent sends sums, the vehicle makes the
  thrust) mode "reference", the sums of (3) and their weights; a law that failed
  mode "law_fault" and the reason;
- ``/uav/<i>/status``  ``corral.AgentStatus``: the agent's status (1 Hz): the age of each
  in-neighbour's share it used, the largest, governor time, saturated ticks, counts;
- ``/swarm``  ``corral.Swarm``, once a tick whose states all came: spread_m, margin_m,
  mean_beta_m;
- ``/config``  ``corral.Config``: every configuration version (version 0 from the scenario).
"""

from __future__ import annotations

from typing import Any

from corral.telemetry import FAULT_PARAMETERS

SWARM, CONFIG, SCENE, STATIC = "/swarm", "/config", "/scene", "/scene/static"
STATIC_EVERY_NS = 1_000_000_000  # /scene/static (and live, /config) again after this long
UAV_KINDS = ("state", "share", "cmd", "status")


def uav_topic(uav_id: int, kind: str) -> str:
    """``/uav/<i>/<kind>`` (kind: state, share, cmd, status, transform)."""
    return f"/uav/{uav_id}/{kind}"


def frame(uav_id: int) -> str:
    """UAV i's body frame in Foxglove's transform tree (child of ``world``)."""
    return f"uav{uav_id}"


# -- JSON schemas --------------------------------------------------------------------------

_NUMBER = {"type": "number"}
_INT = {"type": "integer"}
_VEC = {"type": "object", "properties": {k: _NUMBER for k in "xyz"}, "required": list("xyz")}


def _object(title: str, description: str, properties: dict[str, Any], optional: tuple[str, ...] = ()) -> dict:
    required = [k for k in properties if k not in optional]
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    }


# a configuration's offset, flat (Foxglove's JSON schemas take one type per field): kind
# "none", "circle" (radius, rate, phase, center_m), "constant" (value_m) or "transition"
# (duration_s, and old, new: flat offsets)
_OFFSET = {
    "kind": {"type": "string", "enum": ["none", "circle", "constant", "transition"]},
    "radius_m": _NUMBER,
    "rate_rad_s": _NUMBER,
    "phase_rad": _NUMBER,
    "center_m": _VEC,
    "value_m": _VEC,
    "duration_s": _NUMBER,
}
_FLAT = {"type": "object", "properties": _OFFSET, "required": ["kind"]}
# an edge fault (corral.faults.edge), flat: the edge j -> i (every_edge: all of them), when, and
# its kind's parameters; a trace by its number of points
_FAULT = {
    "type": "object",
    "properties": {
        "kind": {"type": "string"},
        "every_edge": {"type": "boolean"},
        "from_id": _INT,
        "to_id": _INT,
        "start_s": _NUMBER,
        "end_s": _NUMBER,
        "trace_points": _INT,
    }
    | dict.fromkeys(FAULT_PARAMETERS, _NUMBER),
    "required": ["kind", "every_edge", "start_s"],
}

SCHEMAS: dict[str, dict[str, Any]] = {
    "state": _object(
        "corral.UavState",
        "One UAV's state from the plant, with beta = p - Delta, p-bar (2) and the margin to the box",
        {
            "tick": _INT,
            "t_s": _NUMBER,
            "config_version": _INT,
            "position_m": _VEC,
            "velocity_m_s": _VEC,
            "speed_m_s": _NUMBER,
            "beta_m": _VEC,
            "pbar": _VEC,
            "pbar_dot": _VEC,
            "margin_m": _NUMBER,
            "tilt_deg": _NUMBER,
            "yaw_rad": _NUMBER,
            "body_rate_rad_s": _VEC,
        },
        optional=("margin_m",),
    ),
    "share": _object(
        "corral.Share",
        "What agent i tells its out-neighbours: the inputs of the reference dynamics (3)",
        {"tick": _INT, "t_s": _NUMBER, "pbar": _VEC, "pbar_dot": _VEC, "yaw_rad": _NUMBER, "yaw_rate_rad_s": _NUMBER},
    ),
    "cmd": _object(
        "corral.Command",
        "Agent i's command to the plant: thrust and torque (torque mode) or attitude set-points; "
        "tracking onboard, the in-neighbours' sums of (3) that its vehicle flies (reference)",
        {
            "tick": _INT,
            "mode": {"type": "string", "enum": ["torque", "attitude", "reference", "law_fault"]},
            "thrust_n": _NUMBER,
            "thrust_fraction": _NUMBER,
            "torque_body_n_m": _VEC,
            "roll_d_rad": _NUMBER,
            "pitch_d_rad": _NUMBER,
            "yaw_d_rad": _NUMBER,
            "weight": _VEC,
            "diff": _VEC,
            "diff_rate": _VEC,
            "yaw_diff_rad": _NUMBER,
            "reason": {"type": "string"},
        },
        optional=(
            "thrust_n",
            "thrust_fraction",
            "torque_body_n_m",
            "roll_d_rad",
            "pitch_d_rad",
            "yaw_d_rad",
            "weight",
            "diff",
            "diff_rate",
            "yaw_diff_rad",
            "reason",
        ),
    ),
    "status": _object(
        "corral.AgentStatus",
        "Agent i's status (about 1 Hz): how old each in-neighbour's share it used was, and its counts",
        {
            "t_s": _NUMBER,
            "config_version": _INT,
            "share_age_s": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {"from_id": _INT, "age_s": _NUMBER},
                    "required": ["from_id", "age_s"],
                },
            },
            "max_share_age_s": _NUMBER,
            "governor_active_s": _NUMBER,
            "saturated_ticks": _INT,
            "sent": _INT,
            "received": _INT,
            "malformed": _INT,
        },
    ),
    "swarm": _object(
        "corral.Swarm",
        "The swarm at one tick: spread of beta, the smallest margin to the box, mean beta",
        {
            "tick": _INT,
            "t_s": _NUMBER,
            "config_version": _INT,
            "spread_m": _NUMBER,
            "margin_m": _NUMBER,
            "mean_beta_m": _VEC,
        },
        optional=("margin_m",),
    ),
    "config": _object(
        "corral.Config",
        "One version of the swarm's configuration: the graph's edges j -> i, the offsets, the edge faults",
        {
            "version": _INT,
            "source": {"type": "string", "enum": ["scenario", "supervisor"]},
            "edges": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {"from_id": _INT, "to_id": _INT, "weight": _NUMBER},
                    "required": ["from_id", "to_id", "weight"],
                },
            },
            "offsets": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {"uav_id": _INT} | _OFFSET | {"old": _FLAT, "new": _FLAT},
                    "required": ["uav_id", "kind"],
                },
            },
            "forced": {"type": "boolean"},
            "faults": {"type": "array", "items": _FAULT},
            "fault_seed": _INT,
        },
    ),
}


def topic_schemas(ids: list[int]) -> dict[str, dict[str, Any]]:
    """Every JSON topic of a swarm of ``ids`` -> its schema."""
    out = {uav_topic(i, kind): SCHEMAS[kind] for i in ids for kind in UAV_KINDS}
    return out | {SWARM: SCHEMAS["swarm"], CONFIG: SCHEMAS["config"]}
