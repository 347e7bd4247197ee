"""ballmill: restitution."""
