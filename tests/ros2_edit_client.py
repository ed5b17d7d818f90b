"""A stock rclpy client of corral's ROS 2 services, run as its own process by the tests
(``python tests/ros2_edit_client.py --node NAME EDIT_JSON ...``, in the environment of
``ros2_env.loopback_env``): what ``ros2 service call`` does on a ROS 2 machine.

It waits until node ``--node`` offers ``/corral/edit`` (``corral_msgs/srv/Edit``) and
``/corral/pause``, ``/corral/resume`` and ``/corral/reset`` (``std_srvs/srv/Trigger``), calls
``/corral/edit`` once per EDIT_JSON argument in order, then the three Triggers in that order, and
prints one JSON line: the services' types as the graph reports them, and each answer
(``accepted``, ``reason``, ``config_version``; ``success``, ``message``) and its own UDP
sockets (``ros2_env.udp_sockets``: the test checks they are on loopback). Exit 1 if a service
did not appear or a call was not answered within ``--timeout-s``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import rclpy
from corral_msgs.srv import Edit
from rclpy.node import Node
from std_srvs.srv import Trigger

from ros2_env import udp_sockets  # (this script's folder is on sys.path)

SERVICES = {"/corral/edit": Edit, "/corral/pause": Trigger, "/corral/resume": Trigger, "/corral/reset": Trigger}


def call(node: Node, client, request, timeout_s: float):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done():
        raise TimeoutError(f"{client.srv_name}: no answer within {timeout_s:g} s")
    return future.result()


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--node", required=True)
    parser.add_argument("--timeout-s", type=float, default=30.0)
    parser.add_argument("edits", nargs="*")
    args = parser.parse_args()
    rclpy.init()
    node = Node("corral_test_edit_client")
    try:
        clients = {name: node.create_client(srv, name) for name, srv in SERVICES.items()}
        for name, client in clients.items():
            if not client.wait_for_service(timeout_sec=args.timeout_s):
                print(f"{name}: not offered within {args.timeout_s:g} s", file=sys.stderr)
                return 1
        deadline = time.monotonic() + args.timeout_s
        while f"/{args.node}" not in {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()}:
            if time.monotonic() > deadline:
                return 1
            rclpy.spin_once(node, timeout_sec=0.1)
        types = {name: t for name, t in node.get_service_names_and_types() if name in SERVICES}
        answers = []
        for text in args.edits:
            r = call(node, clients["/corral/edit"], Edit.Request(edit=text), args.timeout_s)
            answers.append({"accepted": r.accepted, "reason": r.reason, "config_version": r.config_version})
        triggers = {}
        for name in ("/corral/pause", "/corral/resume", "/corral/reset"):
            r = call(node, clients[name], Trigger.Request(), args.timeout_s)
            triggers[name] = {"success": r.success, "message": r.message}
        sockets = udp_sockets(os.getpid())  # (its DDS participant's, for the test to check)
        print(json.dumps({"types": types, "edits": answers, "triggers": triggers, "sockets": sockets}), flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
