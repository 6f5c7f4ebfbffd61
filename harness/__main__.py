"""`python -m harness` is the `unimoto` command."""

import sys

from harness.cli import main

sys.exit(main())
