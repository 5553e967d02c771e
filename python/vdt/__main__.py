"""``python -m vdt``: the command line (:mod:`vdt.cli`), for where the
``vdt`` script is not on the PATH (a notebook's kernel, a venv not
activated)."""

import sys

from .cli import main

sys.exit(main())
