"""The package version (one place, read by pyproject's consumers and results)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
