"""The application shell (main window hosting the pages) and the ``touche`` command line."""
