"""``python -m lookaround_cli``: the ``lookaround`` command (e.g. under ``torchrun``)."""

import sys

from lookaround_cli.cli.app import main

sys.exit(main())
