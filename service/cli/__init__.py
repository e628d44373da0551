"""The ``ston`` command: the pipeline run in process, files in and out, and plots."""

from .commands import main

__all__ = ["main"]
