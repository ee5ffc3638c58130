"""``python -m mirl_learn.cli``: the ``mirl`` command."""

import sys

from mirl_learn.cli import main

sys.exit(main())
