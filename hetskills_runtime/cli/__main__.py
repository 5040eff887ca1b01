"""``python -m hetskills_runtime.cli``: the ``hetskills`` command."""

import sys

from . import main

sys.exit(main())
