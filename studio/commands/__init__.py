"""One module per ``touche`` subcommand; each exposes ``register(subparsers)``."""
