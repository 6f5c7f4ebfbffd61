"""`python -m unimoto` is the `unimoto` command."""

from unimoto.harness.cli import command

command()
