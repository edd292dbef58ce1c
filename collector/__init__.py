"""Collector: devices, the recording session and its automatic labels, the crash-safe recorder,
mocap import and cleaning, synthetic data sources."""
