"""certgen.cli.app."""
