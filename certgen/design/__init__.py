"""certgen.design."""
