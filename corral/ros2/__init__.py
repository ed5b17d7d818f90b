"""The ROS 2 bridges: a live swarm on ROS 2 topics, either in rmw_zenoh's wire format on the
swarm's Zenoh network (:mod:`corral.ros2.process`, ``corral ros2``) or as a native ROS 2 node
through rclpy on DDS (:mod:`corral.ros2.dds`, ``corral ros2 --rmw dds``; the ``ros2`` extra),
both reading the swarm and building their messages alike (:mod:`corral.ros2.poll`); and a
recording as a rosbag2 bag (:mod:`corral.ros2.bag`, ``corral export --ros2``). Standard ROS 2
Jazzy messages (:mod:`corral.ros2.model`), rmw_zenoh's key expressions and liveliness tokens
(:mod:`corral.ros2.keys`) and its attachment (:mod:`corral.ros2.attachment`). Edits from ROS 2:
what the services take and answer (:mod:`corral.ros2.edits`), served in rmw_zenoh's wire
(:mod:`corral.ros2.services`) or through rclpy (:mod:`corral.ros2.dds_services`). The interface
packages PyPI lacks, tf2_msgs and corral_msgs, built with ROS 2's rosidl generators
(:mod:`corral.ros2.interfaces`, ``corral ros2-interfaces``).
"""
