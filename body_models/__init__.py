"""body_models: part of asymmark."""
