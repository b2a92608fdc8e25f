"""The version of marths (a leaf: the records and the command line read it without importing the package)."""

__version__ = "0.1.0"
