"""certgen.simulate.engine."""
