"""play/ui: the Play page."""
