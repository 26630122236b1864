"""An example motioncard backend plug-in: a PCI motion card behind its vendor's library."""

__version__ = "0.1.0"
