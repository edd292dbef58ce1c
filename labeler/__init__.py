"""Labeler: undoable edits over datasets and QA statistics (Qt-free; the page is labeler.ui)."""
