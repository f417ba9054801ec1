"""ftavc: fault-tolerant active vibration control.

Layers (data flows downwards)::

    models        piezo-beam plants, identified models (sysid)
      |
    controllers   static output feedback (Levine-Athans), H2; controller library
    fdi           Beard-Jones filters, parity relations, RLS
      |
    supervisor    residual evaluation, thresholds, fault modes (hybrid automaton)
      |
    simulation    fault injection, fast closed-loop engine, results
      |
    studies, cli  scenario files, reports, command line
"""

__version__ = "0.1.0"
