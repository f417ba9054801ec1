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


class OutputError(FtavcError, ValueError):
    """An output path cannot be used: not writable, an existing file where a directory
    is wanted, a non-empty directory that is not an earlier ftavc result, or an existing
    data file (without ``--force``)."""


class ResourceError(FtavcError, ValueError):
    """A request is too large for this machine (its memory estimate exceeds the
    available memory) or for a documented limit of ftavc."""


class InputError(FtavcError, ValueError):
    """A command-line option or argument has a value outside its allowed range."""


class DatasetError(ModelError):
    """A data or model file cannot be read: empty, truncated, wrong format, bad field."""


class DesignWarning(UserWarning):
    """A design returned a usable but not fully converged result (the record says why);
    e.g. a Levine-Athans iteration stopped at ``max_iter`` with a stabilising gain."""
