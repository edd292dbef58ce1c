"""Qt widgets of the framework shared by every page (3D scene, plots, the Play view)."""
