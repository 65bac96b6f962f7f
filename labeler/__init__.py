"""labeler: part of asymmark."""
