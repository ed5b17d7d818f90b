"""The ROS 2 interface packages corral uses that PyPI has no wheel of, built from their
definitions here (``tf2_msgs/msg/TFMessage.msg``, ROS 2 geometry2's own, so its type hash is
the real one; ``corral_msgs/srv/Edit.srv``, the ``/corral/edit`` service) with the rosidl
generators Jazzy's wheels bring, compiled with gcc and g++, and installed into a Python
prefix the way the wheels install theirs (``corral ros2-interfaces``; ``make setup`` runs it)."""
