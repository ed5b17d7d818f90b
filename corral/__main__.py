"""``python -m corral``: the same command line as the ``corral`` script (:mod:`corral.commands.cli`).

The one import of the contract package that points up the layers; import-linter's
contract in ``pyproject.toml`` names it as its only exception.
"""

import sys

from corral.commands.cli import main

sys.exit(main())
