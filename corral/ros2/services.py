"""The ROS 2 bridge's service servers, in rmw_zenoh's wire: ``/corral/edit``
(``corral_msgs/srv/Edit``) and ``/corral/pause``, ``/corral/resume``, ``/corral/reset``
(``std_srvs/srv/Trigger``), each request sent on to the supervisor's ``config/edit`` as
``corral edit`` sends it (:func:`corral.net.edits.request_edit`, on the bridge's own
session) and answered with the supervisor's reply (:mod:`corral.ros2.edits`).

As ros2/rmw_zenoh's ``rmw_zenoh_cpp/src/detail/rmw_service_data.cpp`` (``ServiceData``) serves
one: a *complete* Zenoh queryable on the service's key
``<domain>/<service>/<service type>/<RIHS01 hash>`` and a liveliness token of kind ``SS``
(:func:`corral.ros2.keys.service_token`; QoS ROS 2's service default, reliable, volatile,
keep last 10); a request is a query whose payload is the CDR request and whose attachment
is the client's (:mod:`corral.ros2.attachment`: its sequence number, timestamp and GID);
the reply is on the service's key, the CDR response, with an attachment of the request's
sequence number, the wall clock in ns and the *client's* GID (``ServiceData::send_response``),
by which the client matches it to its request.

Bounded: one request at a time, on one thread (a Zenoh callback must not block on a
query); at most :data:`QUEUE_DEPTH` waiting (rmw_zenoh's depth of 10), past that a request
is answered refused at once; each waits at most :data:`EDIT_TIMEOUT_S` for the supervisor.
A request that does not decode (its attachment, its CDR, its edit) is counted and answered
refused; nothing a client sends ends the thread. Without ``edits`` (a ``--secure`` run
without ``--ros2-edits``: the bridge's user may not query ``config/edit``) every request is
answered refused with :data:`corral.ros2.edits.NO_GRANT`.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Optional

import zenoh
from rosbags.typesys import get_types_from_msg

from corral.codec import Rejected
from corral.messages import Edit
from corral.net.edits import request_edit
from corral.ros2 import edits as ros_edits
from corral.ros2.attachment import GID_BYTES, Attachment, decode, encode
from corral.ros2.keys import Qos, data_key, service_token

EDIT_TIMEOUT_S = 5.0  # longest wait for the supervisor's answer to one request
QUEUE_DEPTH = 10  # requests waiting at most (rmw_zenoh's service queue: keep last 10)
SERVICE_QOS = Qos(depth=10)  # rmw_qos_profile_services_default
_STOP = object()


def register_types(store: Any) -> dict[str, tuple[str, str]]:
    """Register the services' request and response types in rosbags' ``store``; service
    type -> (request, response) names in the store."""
    out = {}
    for srvtype, request, response in (
        (ros_edits.EDIT_TYPE, ros_edits.EDIT_REQUEST, ros_edits.EDIT_RESPONSE),
        (ros_edits.TRIGGER_TYPE, ros_edits.TRIGGER_REQUEST, ros_edits.TRIGGER_RESPONSE),
    ):
        names = []
        for suffix, text in (("_Request", request), ("_Response", response)):
            types = get_types_from_msg(text, srvtype + suffix)
            store.register(types)
            names.append(next(iter(types)))  # (rosbags names it <pkg>/srv/msg/<Name>_Request)
        out[srvtype] = (names[0], names[1])
    return out


@dataclass
class ServiceCounts:
    requests: int = 0
    malformed: int = 0
    busy: int = 0  # answered refused because QUEUE_DEPTH were waiting
    last_malformed: str = ""

    def line(self) -> str:
        """What the bridge prints on stderr at exit."""
        return f"corral ros2: services: {self.requests} requests, {self.malformed} malformed, {self.busy} busy"


class _Service:
    def __init__(self, name: str, srvtype: str, type_hash: str, key: str, token: str, names: tuple[str, str]) -> None:
        self.name, self.srvtype, self.type_hash, self.key, self.token = name, srvtype, type_hash, key, token
        self.request_type, self.response_type = names
        self.queryable: Optional[zenoh.Queryable] = None


class Services:
    """The bridge's services on ``session`` (node ``node`` of ``zid``, entity ids from
    ``first_entity_id``); ``version()`` the newest configuration version the bridge knows."""

    def __init__(
        self,
        session: zenoh.Session,
        swarm: str,
        store: Any,
        *,
        domain: int,
        zid: str,
        node_id: int,
        node: str,
        first_entity_id: int,
        edits: bool,
        version: Callable[[], int],
        timeout_s: float = EDIT_TIMEOUT_S,
    ) -> None:
        self.session, self.swarm, self.store = session, swarm, store
        self.edits, self.version, self.timeout_s = edits, version, timeout_s
        self.counts = ServiceCounts()
        self.lock = threading.Lock()  # the counts
        names = register_types(store)
        self.services: list[_Service] = []
        for entity_id, (name, (srvtype, type_hash)) in enumerate(ros_edits.SERVICES.items(), start=first_entity_id):
            key = data_key(domain, name, srvtype, type_hash)
            token = service_token(domain, zid, node_id, entity_id, node, name, srvtype, type_hash, SERVICE_QOS)
            self.services.append(_Service(name, srvtype, type_hash, key, token, names[srvtype]))
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_DEPTH)
        self.thread = threading.Thread(target=self._work, name="ros2-services", daemon=True)
        self.tokens: list[Any] = []

    def start(self) -> None:
        """Declare each queryable, then its token (a client that sees the token finds the
        queryable), and start the thread that answers."""
        self.thread.start()
        liveliness = self.session.liveliness()
        for s in self.services:
            s.queryable = self.session.declare_queryable(s.key, lambda q, s=s: self._on_query(s, q), complete=True)
            self.tokens.append(liveliness.declare_token(s.token))

    def _on_query(self, service: _Service, query: zenoh.Query) -> None:
        with self.lock:  # (Zenoh's callbacks may run on several threads)
            self.counts.requests += 1
        try:
            self.queue.put_nowait((service, query))
        except queue.Full:
            with self.lock:
                self.counts.busy += 1
            self._reply(service, query, (False, f"busy: {QUEUE_DEPTH} requests are waiting", self.version()))

    def _work(self) -> None:
        while (item := self.queue.get()) is not _STOP:
            service, query = item
            try:
                answer = self.handle(service, query)
            except Exception as exc:  # (nothing a client sends may end the thread or leave it unanswered)
                with self.lock:
                    self.counts.malformed += 1
                answer = ros_edits.refused(f"the request could not be handled ({type(exc).__name__})", self.version())
            try:
                self._reply(service, query, answer)
            except Exception as exc:  # (a broken link must not end the thread)
                print(f"corral ros2: could not answer {service.name}: {exc}", file=sys.stderr, flush=True)

    def handle(self, service: _Service, query: zenoh.Query) -> tuple[bool, str, int]:
        """(accepted, reason, config_version) for one request."""
        request = self._request(service, query)
        if isinstance(request, str):
            with self.lock:
                self.counts.malformed += 1
                self.counts.last_malformed = request
            return ros_edits.refused(request, self.version())
        if not self.edits:
            return ros_edits.refused(ros_edits.NO_GRANT, self.version())
        reply = request_edit(self.session, self.swarm, request, timeout_s=self.timeout_s)
        return ros_edits.answer(reply, self.version(), self.timeout_s)

    def _request(self, service: _Service, query: zenoh.Query) -> Edit | str:
        """The edit a request asks for, or why it is malformed (one line)."""
        if query.attachment is None or decode(query.attachment.to_bytes()) is None:
            return f"malformed request: no rmw_zenoh attachment (sequence number, timestamp, {GID_BYTES}-byte GID)"
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            message = self.store.deserialize_cdr(payload, service.request_type)
        except Exception as exc:  # (rosbags raises several kinds on a short or broken payload)
            return f"malformed request: not a CDR {service.srvtype} request ({type(exc).__name__})"
        if service.srvtype == ros_edits.TRIGGER_TYPE:
            return ros_edits.TRIGGERS[service.name]
        edit = ros_edits.decode_edit(message.edit)
        return edit.reason if isinstance(edit, Rejected) else edit

    def _reply(self, service: _Service, query: zenoh.Query, answer: tuple[bool, str, int]) -> None:
        """The CDR response on the service's key, with the request's sequence number and the
        client's GID in the attachment (a request without one: 0 and a zero GID)."""
        accepted, reason, version = answer
        if service.srvtype == ros_edits.TRIGGER_TYPE:
            response = self.store.types[service.response_type](success=accepted, message=reason)
        else:
            response = self.store.types[service.response_type](accepted=accepted, reason=reason, config_version=version)
        asked = decode(query.attachment.to_bytes()) if query.attachment is not None else None
        sequence, gid = (asked.sequence_number, asked.source_gid) if asked is not None else (0, bytes(GID_BYTES))
        try:
            payload = bytes(self.store.serialize_cdr(response, service.response_type))
            query.reply(service.key, payload, attachment=encode(Attachment(sequence, time.time_ns(), gid)))
        finally:
            query.drop()

    def close(self) -> None:
        """Undeclare the tokens and queryables; requests still waiting are dropped unanswered."""
        for token in self.tokens:
            token.undeclare()
        for s in self.services:
            if s.queryable is not None:
                s.queryable.undeclare()
        while True:
            try:
                item = self.queue.get_nowait()
            except queue.Empty:
                break
            item[1].drop()
        with contextlib.suppress(queue.Full):
            self.queue.put_nowait(_STOP)
