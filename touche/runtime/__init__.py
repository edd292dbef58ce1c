"""touche/runtime."""
