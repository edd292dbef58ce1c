"""The gesture recogniser's trainer (the paper's causal 1-D convolution), one job a module.

``config`` (the one dataclass and the presets) and ``data`` (streams, splits, windows) sit
below ``model`` (the torch network and its bundle) and ``evaluate`` (the report, on the numpy
runtime), with ``plots`` beside it; ``train`` and ``export`` are on top. ``config``, ``data``,
``evaluate`` and ``plots`` import no torch (contracts in ``setup.cfg``). ``toy`` makes small
synthetic streams for tests and benches.
"""
