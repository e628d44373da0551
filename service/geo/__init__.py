"""Geometry and coordinates, framework-free: the GeoJSON a request sends, the
working plane it is solved in, and what the answer is checked against.

Nothing here imports a web framework or a database driver; the pipeline, the
web service and the CLI all build on it.
"""
