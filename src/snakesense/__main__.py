"""``python -m snakesense ...``: the same as ``snakesense ...``."""

import sys

from .cli import main

sys.exit(main())
