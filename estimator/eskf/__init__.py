"""The error-state Kalman filter.

State layout, parameters, bookkeeping memory, prediction, one module per fusion, pad alignment,
the per-sample step and the flight phases.
"""
