"""``python -m meshmimic_frontend`` is the same as the ``meshmimic-frontend`` command."""

import sys

from .cli import main

sys.exit(main())
