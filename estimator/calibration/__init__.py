"""IMU calibration.

The sensor models, still-interval detection, the six-position fit and a calibration session's
solver.
"""
