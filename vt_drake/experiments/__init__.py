"""Experiments: sweeps over one pipeline (collection → representation → locator → policy → evaluation)."""
