"""Path tracking for the repeat: unicycle MPC, speed schedule, path tracker, safety supervisor.

Modules (import them directly; this package imports nothing heavy itself):

- :mod:`virtr.control.mpc` -- linear time-varying unicycle MPC solved with OSQP.
- :mod:`virtr.control.speed` -- reference speed along the taught path.
- :mod:`virtr.control.tracker` -- progress along the path, horizon reference, MPC call, goal.
- :mod:`virtr.control.supervisor` -- latched stop on lost localization, corridor or solver.

Control depends only on :mod:`virtr.core`; it sees estimated poses, never the truth.
"""
