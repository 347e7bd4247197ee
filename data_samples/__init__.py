"""ballmill: data_samples."""
