"""The version of roloma (layer 0: any module may import it without loading the package API)."""

__version__ = "0.1.0"
