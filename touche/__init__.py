"""Touché: the framework a game would embed (data model, geometry, features, runtime).

Everything in this package runs on numpy/scipy/h5py; Qt lives only in ``touche.ui``.
"""

__version__ = "0.1.0"


class ToucheError(Exception):
    """An error meant for the user: one clear line, no traceback."""
