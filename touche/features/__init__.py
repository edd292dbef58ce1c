"""touche/features."""
