"""tdlab's version, in a module of its own: any layer may import it without importing the package's top (``docs/design.md``)."""

__version__ = "0.1.0"
