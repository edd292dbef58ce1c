"""labeler/ui."""
