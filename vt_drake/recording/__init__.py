"""MCAP recording of the station's streams, and reading logs back for training."""
