"""Figures of merit of a fault-tolerant run (moved to :mod:`ftavc.evaluation.events`,
the one home of the event / detection / false-alarm / isolation definitions; this
module re-exports it for the studies)."""

from ..evaluation.events import code_name, distinct_sequence, evaluate_run, fault_events

__all__ = ["fault_events", "evaluate_run", "distinct_sequence", "code_name"]
