"""collector/devices."""
