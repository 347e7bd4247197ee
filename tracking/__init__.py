"""ballmill: tracking."""
