"""The package version (one place; imported by the package and by every module that writes it)."""

__version__ = "0.1.0"
