"""Apogee's benchmarks: each ``bench/<name>.py`` with a ``main()`` prints its figures.

Run them all with ``python -m bench`` (``make bench``) or some with ``python -m bench tlog_read``.
They write nothing into the repository (temporary folders, or ``bench/out/``, which git ignores).
"""
