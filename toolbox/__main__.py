"""``python -m toolbox``: the same as the ``fivebar-smc`` command."""

import sys

from toolbox.cli import main

sys.exit(main())
