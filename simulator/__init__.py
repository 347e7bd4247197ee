"""ballmill: simulator."""
