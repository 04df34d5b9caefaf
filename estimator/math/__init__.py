"""Pure math on numpy arrays.

Quaternions, ZYX Euler angles, attitude propagation, geodesy, the numba helpers and physical
constants.
"""
