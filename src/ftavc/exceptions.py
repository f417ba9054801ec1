"""Project exceptions.

Every error raised on bad input is a :class:`ValueError` subclass, so callers that
catch ``ValueError`` keep working; the subclasses let tests and users tell the
causes apart.
"""

from __future__ import annotations


class FtavcError(Exception):
    """Base class of every ftavc exception."""


class ModelError(FtavcError, ValueError):
    """A model, matrix or parameter is malformed (shape, finiteness, range)."""


class DesignError(FtavcError, ValueError):
    """A synthesis cannot be carried out: a solvability condition fails.

    The message names the condition that failed (e.g. ``rank(C F) = 1 < 2``).
    """


class DetectabilityError(DesignError):
    """The fault set is not (mutually) detectable by the requested filter."""


class ScenarioError(FtavcError, ValueError):
    """A scenario file has an unknown key, a wrong type or an out-of-range value."""
