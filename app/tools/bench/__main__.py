"""``python -m cocarry.app.tools.bench``: the same as ``cocarry bench``."""

import sys

from .command import main

sys.exit(main())
