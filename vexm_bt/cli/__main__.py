"""``python -m vexm_bt.cli``: the ``vexm`` command."""

import sys

from vexm_bt.cli import main

sys.exit(main())
