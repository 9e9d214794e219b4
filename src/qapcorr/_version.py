"""The package version, in a leaf module: :mod:`qapcorr.shapes.cache` keys entries on it without
importing the package root (which would make an import cycle)."""

__version__ = "0.1.0"
