"""Sample-time helpers: the one place that reads python-control's ``dt`` convention.

python-control encodes the time base in ``sys.dt``: ``0`` continuous, ``None`` unspecified
(treated as continuous here), a positive float the sample time in seconds, and ``True`` a
discrete system with an unspecified sample time. ``True`` is refused: every discrete model in
ftavc carries its sample time, because fault directions, ZOH and noise levels depend on it.

The implementation sits in the foundation layer (:mod:`ftavc._validation`, so that the input
checks below ``lti`` use the same rule); import it from :mod:`ftavc.lti`.
"""

from __future__ import annotations

from .._validation import is_discrete, sample_time

__all__ = ["is_discrete", "sample_time"]
