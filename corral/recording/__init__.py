"""MCAP recordings of corral's messages: the file format, one channel per key with msgpack
payloads, written and read (:mod:`corral.recording.mcap_file`); the recorder process
(:mod:`corral.recording.process`, ``corral record``); and the paper's figures drawn from a
recording (:mod:`corral.recording.figures`, ``corral plot``).
"""
