"""The DDS node's services (``corral ros2 --rmw dds``): the same four as the rmw_zenoh
bridge's (:mod:`corral.ros2.services`), served through rclpy on the node's own context:
``/corral/edit`` (``corral_msgs/srv/Edit``, when corral_msgs is installed: ``corral
ros2-interfaces`` builds it) and ``/corral/pause``, ``/corral/resume``, ``/corral/reset``
(``std_srvs/srv/Trigger``). Each request is decoded and answered as :mod:`corral.ros2.edits`
says and sent on to the supervisor's ``config/edit`` as ``corral edit`` sends it
(:func:`corral.net.edits.request_edit`, on the node's Zenoh session).

Bounded: the node's executor runs one callback at a time (one request, waiting at most
:data:`corral.ros2.services.EDIT_TIMEOUT_S` for the supervisor), and a service's requests
wait in its QoS queue (ROS 2's service default, keep last 10: past that DDS drops the oldest
unanswered, where the rmw_zenoh bridge answers ``busy``). A request whose edit does not
decode is counted and answered refused, and nothing a client sends ends the executor's
thread; without ``edits`` every request is answered refused with
:data:`corral.ros2.edits.NO_GRANT`.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from typing import Any

from corral.codec import Rejected
from corral.net.edits import request_edit
from corral.ros2 import edits as ros_edits
from corral.ros2.services import EDIT_TIMEOUT_S, ServiceCounts


def _service_class(srvtype: str):
    """The installed service class of ``pkg/srv/Name`` (None: its package is not installed)."""
    package, _, name = srvtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.srv"), name)
    except ModuleNotFoundError as exc:
        if exc.name not in (package, f"{package}.srv"):
            raise
        return None


class DdsServices:
    """The services on ``dds`` (a :class:`corral.ros2.dds.Ros2DdsNode`); :attr:`missing` the
    services whose type is not installed (not served)."""

    def __init__(self, dds: Any, *, edits: bool, timeout_s: float = EDIT_TIMEOUT_S) -> None:
        self.dds, self.edits, self.timeout_s = dds, edits, timeout_s
        self.counts = ServiceCounts()
        self.services: list[Any] = []
        self.missing: list[str] = []
        for name, (srvtype, _hash) in ros_edits.SERVICES.items():
            cls = _service_class(srvtype)
            if cls is None:
                self.missing.append(name)
                continue
            self.services.append(dds.node.create_service(cls, name, self._callback(name, srvtype)))

    def _callback(self, name: str, srvtype: str) -> Callable[[Any, Any], Any]:
        def answer(request: Any, response: Any) -> Any:
            try:
                accepted, reason, version = self.handle(name, srvtype, request)
            except Exception as exc:  # (an exception out of a callback would end the executor's thread)
                self.counts.malformed += 1
                reason = f"the request could not be handled ({type(exc).__name__})"
                accepted, reason, version = ros_edits.refused(reason, self.dds.poller.config_version())
            if srvtype == ros_edits.TRIGGER_TYPE:
                response.success, response.message = accepted, reason
            else:
                response.accepted, response.reason, response.config_version = accepted, reason, version
            return response

        return answer

    def handle(self, name: str, srvtype: str, request: Any) -> tuple[bool, str, int]:
        """(accepted, reason, config_version) for one request."""
        self.counts.requests += 1
        version = self.dds.poller.config_version
        if srvtype == ros_edits.TRIGGER_TYPE:
            edit = ros_edits.TRIGGERS[name]
        else:
            edit = ros_edits.decode_edit(request.edit)
            if isinstance(edit, Rejected):
                self.counts.malformed += 1
                self.counts.last_malformed = edit.reason
                return ros_edits.refused(edit.reason, version())
        if not self.edits:
            return ros_edits.refused(ros_edits.NO_GRANT, version())
        try:
            reply = request_edit(self.dds.session, self.dds.swarm, edit, timeout_s=self.timeout_s)
        except Exception as exc:  # (a closed session at the end of the run: refused, never a crash)
            return ros_edits.refused(f"the supervisor could not be asked ({exc})", version())
        return ros_edits.answer(reply, version(), self.timeout_s)

    def close(self) -> None:
        for service in self.services:
            self.dds.node.destroy_service(service)
        print(self.counts.line(), file=sys.stderr)


def attach(edits: bool) -> Callable[[Any], Callable[[], None]]:
    """The DDS node's hook (:func:`corral.ros2.dds.main`'s ``attach``) that serves them."""

    def add(dds: Any) -> Callable[[], None]:
        services = DdsServices(dds, edits=edits)
        if services.missing:  # (corral_msgs: corral ros2-interfaces; std_srvs: the ros2 extra)
            packages = sorted({ros_edits.SERVICES[name][0].split("/")[0] for name in services.missing})
            dds.line += f" (no {', '.join(services.missing)}: {' and '.join(packages)} not installed)"
        return services.close

    return add
