"""ballmill: compare."""
