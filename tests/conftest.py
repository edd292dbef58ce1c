"""Fixtures shared by every test package."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real third-party files), or skip when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"third-party test data not found at {SHARED_DATA}")
    return SHARED_DATA


def pytest_configure(config) -> None:
    # the app's settings (recent files) and its log go to a scratch folder, never the user's
    import os
    import tempfile

    scratch = tempfile.mkdtemp(prefix="touche-tests-home-")
    os.environ["XDG_CONFIG_HOME"] = os.path.join(scratch, "config")
    os.environ["XDG_STATE_HOME"] = os.path.join(scratch, "state")
    # Every GL view of the process shares one set of OpenGL resources, as in the app (see
    # touche.ui.scene.share_gl_contexts); must happen before the QApplication exists.
    try:
        from touche.ui.scene import share_gl_contexts
    except ImportError:  # Qt not installed: the Qt tests skip themselves
        return
    share_gl_contexts()
