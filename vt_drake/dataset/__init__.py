"""The self-supervised dataset: collection to MCAP, labels derived from the logs, a training view."""
