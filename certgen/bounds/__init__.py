"""certgen.bounds.cascade."""
