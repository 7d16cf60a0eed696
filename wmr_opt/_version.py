"""The package version, in a module of its own: lower layers read it without the package root."""

__version__ = "0.1.0"
