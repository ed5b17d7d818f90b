"""The echoing end of bench/transport.py's dora row (``dora run dataflow.yml``)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent.parent))
from bench.transport import dora_end  # noqa: E402

dora_end("pong")
