"""The Foxglove bridge: a live swarm on a Foxglove WebSocket (:mod:`corral.foxglove.process`,
``corral foxglove``) and a recording exported for the Foxglove app
(:mod:`corral.foxglove.export`, ``corral export --foxglove``); the channels' topics and JSON
schemas (:mod:`corral.foxglove.model`) and its 3D scene (:mod:`corral.foxglove.scene`), both
fed by :class:`corral.telemetry.Telemetry`.
"""
