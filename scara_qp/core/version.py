"""The package version (pyproject.toml's, tested to agree)."""

__version__ = "0.1.0"
