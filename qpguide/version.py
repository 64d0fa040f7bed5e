"""The version of qpguide (one place; the package metadata reads it from here)."""

__version__ = "0.2.0"
