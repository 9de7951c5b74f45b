"""The station's LeafSystems, one per module."""
