"""certgen.check.cascade."""
