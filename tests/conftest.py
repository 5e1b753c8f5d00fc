"""Shared test set-up: puts tests/ on sys.path, so tests import the third-party-shaped plants as ``plants``."""
