"""Edits from ROS 2: what the bridge's services take and answer. Pure (no I/O): the
service servers themselves, in rmw_zenoh's wire, are :mod:`corral.ros2.services`.

- ``/corral/edit``, type ``corral_msgs/srv/Edit``
  (``corral/ros2/interfaces/corral_msgs/srv/Edit.srv``): the request's ``edit`` is the
  JSON of one corral edit, exactly as ``corral edit`` and the dashboard send it to the
  supervisor's ``config/edit`` (:class:`corral.messages.Edit`, tag field ``type``:
  ``{"type": "add_edge", "from_id": 1, "to_id": 4, "weight": 1.0}``);
  :func:`decode_edit` decodes it with corral's own decoder (:mod:`corral.codec`) and is
  stricter in one way: a field the edit does not have is refused (the supervisor's decoder
  would ignore it, and a misspelt ``wieght`` would fly the default weight). The response is
  the supervisor's :class:`~corral.messages.EditReply` (:func:`answer`): ``accepted``,
  ``reason``, ``config_version`` (the version in force after the edit);
- ``/corral/pause``, ``/corral/resume``, ``/corral/reset``, type ``std_srvs/srv/Trigger``
  (no request fields): :data:`TRIGGERS`, answered ``success`` = accepted, ``message`` = the
  reason; for a ROS 2 user without corral_msgs.

Each refusal is one line naming what is wrong, as corral's other refusals. The type hashes
are ROS 2's own: ``tests/test_ros2_edits.py`` recomputes :data:`EDIT_HASH` from the
``.srv`` with rosidl_generator_type_description and reads :data:`TRIGGER_HASH` from
std_srvs' installed type description.
"""

from __future__ import annotations

from typing import Optional, Union, get_args

import msgspec

from corral.codec import Rejected, json_decoder
from corral.messages import Edit, EditReply, Pause, Reset

EDIT_SERVICE = "/corral/edit"
EDIT_TYPE = "corral_msgs/srv/Edit"
EDIT_HASH = "RIHS01_3054ec4142ecbc1829dcd66ce73c97274f05ad67d1e48f44e1e0cee5067d3145"
# The request's and response's fields (Edit.srv's, without its comments), for rosbags' CDR
EDIT_REQUEST = "string edit\n"
EDIT_RESPONSE = "bool accepted\nstring reason\nuint32 config_version\n"
TRIGGER_TYPE = "std_srvs/srv/Trigger"
TRIGGER_HASH = "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"
TRIGGER_REQUEST = ""  # no fields (CDR: the one byte ROS 2 gives an empty structure)
TRIGGER_RESPONSE = "bool success\nstring message\n"
TRIGGERS: dict[str, Edit] = {"/corral/pause": Pause(True), "/corral/resume": Pause(False), "/corral/reset": Reset()}
SERVICES: dict[str, tuple[str, str]] = {  # service name -> (type, RIHS01 hash)
    EDIT_SERVICE: (EDIT_TYPE, EDIT_HASH),
    **{name: (TRIGGER_TYPE, TRIGGER_HASH) for name in TRIGGERS},
}
MAX_EDIT_CHARS = 65536  # a longer request is refused undecoded (the largest edit, set_edges, is far below)
UINT32_MAX = (1 << 32) - 1
GRANT_FLAG = "--ros2-edits"
NO_GRANT = (
    "this ROS 2 bridge holds no edit credentials (corral up grants them with "
    f"{GRANT_FLAG}, in a --secure run or with --ros2-rmw dds)"
)

_DECODE = json_decoder(Edit)
_BY_TAG = {cls.__struct_config__.tag: cls for cls in get_args(Edit)}
_TAGS = ", ".join(_BY_TAG)


def decode_edit(text: str) -> Union[Edit, Rejected]:
    """One request's ``edit`` string as a corral edit, or why not (one line): not JSON, not
    an object, no or an unknown ``type``, a field it does not have, a field of the wrong type.
    Never raises, whatever the string."""
    if len(text) > MAX_EDIT_CHARS:
        return Rejected(f"the edit is {len(text)} characters, at most {MAX_EDIT_CHARS}")
    try:
        raw = msgspec.json.decode(text)
    except msgspec.DecodeError as exc:
        return Rejected(f"the edit is not JSON ({exc})")
    except RecursionError:  # (msgspec's own, for arrays or objects nested past its limit)
        return Rejected("the edit nests too deep to be one of corral's edits")
    if not isinstance(raw, dict):
        return Rejected(f"the edit is not a JSON object (got {type(raw).__name__}), e.g. {_EXAMPLE}")
    tag = raw.get("type")
    if not isinstance(tag, str) or tag not in _BY_TAG:
        named = repr(tag) if isinstance(tag, str) else msgspec.json.encode(tag).decode()[:40]
        said = 'no "type"' if tag is None else f"unknown type {named}"
        return Rejected(f"{said}: one of {_TAGS}")
    fields = _BY_TAG[tag].__struct_fields__
    unknown = [k for k in raw if k != "type" and k not in fields]
    if unknown:
        return Rejected(f"{tag} has no field {unknown[0]!r} (its fields: {', '.join(fields)})")
    edit = _DECODE(text.encode())
    if isinstance(edit, Rejected):
        return Rejected(f"bad {tag}: {edit.reason.partition(': ')[2] or edit.reason}")
    return edit


_EXAMPLE = '{"type": "add_edge", "from_id": 1, "to_id": 4, "weight": 1.0}'


def answer(reply: Optional[EditReply], known_version: int, timeout_s: float) -> tuple[bool, str, int]:
    """(accepted, reason, config_version) of the supervisor's reply; None: it did not answer
    within ``timeout_s`` (refused, with the newest version the bridge knows)."""
    if reply is None:
        return False, f"the supervisor did not answer within {timeout_s:g} s", _uint32(known_version)
    return reply.accepted, reply.reason, _uint32(reply.version)


def refused(reason: str, known_version: int) -> tuple[bool, str, int]:
    """A request refused by the bridge itself (never sent to the supervisor)."""
    return False, reason, _uint32(known_version)


def _uint32(version: int) -> int:
    return min(max(int(version), 0), UINT32_MAX)
