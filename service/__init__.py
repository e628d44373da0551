"""The STON route service: GeoJSON in, tightened routes, smooth paths and hulls out.

The ASGI app is :data:`service.web.app.app`.  All geometry work is done by
:mod:`ston_core`; this package parses GeoJSON, chooses a metric working CRS,
turns line and polygon obstacles into point obstacles and answers errors as
RFC 9457 problem documents.
"""

#: The name the package is published under (``pip install ston-route``); its
#: command is ``ston`` and its import packages ``ston_core``, ``ston_plan`` and
#: ``service``.
DISTRIBUTION = "ston-route"
