"""The constants every part of the service shares, each given once."""

from __future__ import annotations

LONLAT_CRS = "EPSG:4326"  # RFC 7946: GeoJSON without a crs is WGS 84 lon/lat (x = lon, y = lat here)
M_PER_DEG_LAT = 110_574.0  # a degree of latitude on the WGS 84 ellipsoid at its shortest, at the equator
M_PER_DEG_LON = 111_320.0  # a degree of longitude at the equator; times cos(latitude) elsewhere
EARTH_MEAN_RADIUS_M = 6_371_008.8  # WGS 84's mean radius, R1 = (2a + b) / 3
EARTH_LEAST_RADIUS_M = 6_335_439.0  # WGS 84's smallest radius of curvature, the meridian's at the equator
CLIENT_CLOSED = 499  # the status of an answer the client hung up before (nginx's); the access log records it
