"""``python -m raytrace``: the command line (see ``raytrace.cli``)."""

import sys

from .cli import main

sys.exit(main())
