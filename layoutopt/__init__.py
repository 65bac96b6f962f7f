"""layoutopt: part of asymmark."""
