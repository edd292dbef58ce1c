"""Play: the interactive fight as a designer sees it (Qt-free): sources, presets, the event log, stats, recording and video."""
