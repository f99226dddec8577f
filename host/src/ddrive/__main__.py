"""``python -m ddrive``: the ddrive CLI."""

import sys

from .cli import main

sys.exit(main())
