"""``python -m snakesense.cli ...``: the same as ``snakesense ...``."""

import sys

from . import main

sys.exit(main())
