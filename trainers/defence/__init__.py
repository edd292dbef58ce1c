"""The defence model's trainer (one network, one set of weights per grid point), one job a module.

``config`` (the dataclass, the presets, the paper's figures) and ``data`` (clips as training
examples, noise, rollouts, splits) sit below ``model`` (the grid-blended network in torch and
its bundle) and ``evaluate`` (the report, on the numpy runtime), with ``plots`` beside it;
``train`` and ``export`` are on top. ``config``, ``data``, ``evaluate`` and ``plots`` import
no torch (contracts in ``setup.cfg``).
"""
