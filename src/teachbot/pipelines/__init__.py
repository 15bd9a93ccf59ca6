"""Pipelines that chain several steps end to end (e.g. teach: videos -> reward -> trained policy)."""
