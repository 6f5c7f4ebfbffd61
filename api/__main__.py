"""`python -m unimoto` is the `unimoto` command."""

import sys

from unimoto.harness.cli import main

sys.exit(main())
