"""collector/mocap."""
