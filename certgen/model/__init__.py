"""certgen.model.core."""
