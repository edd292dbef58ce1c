"""collector/ui."""
