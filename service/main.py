"""The ASGI entry point, ``service.main:app`` (uvicorn, the image, the README).

The app itself is built in :mod:`service.web.app`.
"""

from .web.app import app, create_app

__all__ = ["app", "create_app"]
