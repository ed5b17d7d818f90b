"""The Zenoh shell every process shares: flags to ``zenoh.Config`` and opening a session
(:mod:`corral.net.session`, :mod:`corral.net.connect`), the decode-and-count subscriber
(:mod:`corral.net.receive`), the plant's states, edit and fault clients, the link-fault proxy,
secure mode's files and certificates (:mod:`corral.net.secure`, :mod:`corral.net.certs`).
"""
