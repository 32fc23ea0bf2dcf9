"""``python -m cocarry.app.tools.soak``: the same as ``cocarry soak``."""

import sys

from .command import main

sys.exit(main())
