"""Bundled RASP .eng motor files (MIT, RocketPy-Team/RocketPy data/motors @ d41dd11; see README.md)."""
