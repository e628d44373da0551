"""The HTTP service: the app, its routes, body reading, streams, admission and logs.

The ASGI entry point stays :data:`service.main.app`.
"""
