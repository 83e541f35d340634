"""The experiments of the MMAM graph (the top layer: it may import every other package)."""
