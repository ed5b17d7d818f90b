# bench/transport.py's dora row: two Python nodes, ping and pong, each its own process;
# `dora run` (the daemon) routes between them. Every input's queue holds 100000 messages:
# dora drops the oldest input past queue_size (default 10), and the throughput run counts
# what the pong end receives.
nodes:
  - id: ping
    path: ping.py
    inputs:
      reply:
        source: pong/reply
        queue_size: 100000
    outputs:
      - request
  - id: pong
    path: pong.py
    inputs:
      request:
        source: ping/request
        queue_size: 100000
    outputs:
      - reply
