"""Test-only stand-in for corrade (no wheels for Python 3.11): habitat-lab imports it, never calls it here."""
