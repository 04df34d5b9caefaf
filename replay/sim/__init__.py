"""The flight simulator and what it draws on.

Rocket configuration, presets, motors, atmosphere, calibration poses, the demo flight.
"""
