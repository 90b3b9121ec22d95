"""certgen.pipeline.cascade."""
