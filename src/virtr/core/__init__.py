"""Core geometry, shared types and errors. No I/O and no heavy imports."""
