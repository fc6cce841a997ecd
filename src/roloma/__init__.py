"""roloma."""
