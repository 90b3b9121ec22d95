"""certgen.numeric."""
