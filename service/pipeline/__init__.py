"""A request's stages, the same for the web service, a batch, the fleet and the CLI:
parse, place in the working plane, solve, draw, serialise.

The pipeline imports geometry (:mod:`service.geo`) and the layer stores
(:mod:`service.layers`), never the web layer.
"""
