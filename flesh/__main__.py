"""``python -m flesh`` is the ``flesh`` command (:mod:`flesh.cli`)."""

import sys

from flesh.cli import main

sys.exit(main())
