"""``python -m service.cli``: the ``ston`` command."""

import sys

from .commands import main

sys.exit(main())
