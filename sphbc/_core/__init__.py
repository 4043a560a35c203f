"""Compiled hot loops of sphbc (private; use the public Python layer)."""
