"""``python -m drmpc`` runs the command line (how ``drmpc launch`` starts its agents)."""

import sys

from .cli import main

sys.exit(main())
