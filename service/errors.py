"""The failures raised below the web layer by name: the layer stores' and the
limits of their work, which are not the request's fault as written, and what
is wrong with a CRS a request named (:class:`BadCRS`), which the reader of
the request says at the member that named it.

Each class has its row in the one error table, :data:`service.problems.ERRORS`,
which turns it into a problem document wherever it is raised: in a
request, a stream, a batch's route or a layer write.  This module imports
nothing of the service, so every layer of it can raise these.
"""

from __future__ import annotations


class ServiceError(Exception):
    """A failure with a row of its own in the error table."""


class StoreUnavailable(ServiceError):
    """The layer store cannot be reached: layer requests get 503, inline ones go on."""


class StoreBusy(ServiceError):
    """Every connection to the layer store is in use: retry in a moment (the store itself is fine)."""


class StoreFull(ServiceError):
    """The layer store has no room left for a write; the version in force is untouched."""


class VersionGone(ServiceError):
    """The version a reader was sent to has been replaced twice since: read the layer again."""


class LayerChanged(ServiceError):
    """A layer was replaced or removed while a request read it, twice over: retry."""


class PreconditionFailed(ServiceError):
    """A write's ``If-Match`` names a version that is not the one in force."""

    def __init__(self, message: str, current: str | None) -> None:
        super().__init__(message)
        self.current = current


class TooMuchData(ServiceError):
    """A layer fetch would read more vertices than the request may solve; counted from the index first."""

    def __init__(self, message: str, pointer: str = "/obstacles") -> None:
        super().__init__(message)
        self.pointer = pointer


class BadCRS(ServiceError):
    """A CRS text the service cannot read as a CRS: not a string, or empty."""


class UnknownCRS(BadCRS):
    """No CRS PROJ knows is named by the text (or the text is too long, or has too many parameters,
    to be tried)."""


class UnsupportedCRS(BadCRS):
    """The text names something a path cannot be worked in: an operation (a PROJ pipeline), or a
    CRS neither geographic nor projected."""


class Deadline(ServiceError):
    """The request's deadline came before its obstacles were all read: nothing could be solved."""
