"""The baseline design Apogee started from (docs/glossary.md).

The piecewise thrust curve, linear mass, the body-acceleration model and the first-order
quaternion filter, kept as named options and diagnostics.
"""
