import sys

from lookaround_cli.cli.app import main

sys.exit(main())
