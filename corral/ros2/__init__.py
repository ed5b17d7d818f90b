"""The ROS 2 bridge: a live swarm on ROS 2 topics in rmw_zenoh's wire format
(:mod:`corral.ros2.process`, ``corral ros2``) and a recording as a rosbag2 bag
(:mod:`corral.ros2.bag`, ``corral export --ros2``); standard ROS 2 Jazzy messages
(:mod:`corral.ros2.model`), rmw_zenoh's key expressions and liveliness tokens
(:mod:`corral.ros2.keys`) and its attachment (:mod:`corral.ros2.attachment`).
"""
