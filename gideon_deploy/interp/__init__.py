"""Interpreters: float.py (float64 reference of the supported ops) and int8.py (the integer specification)."""
