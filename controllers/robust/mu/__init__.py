"""Bounds of the structured singular value: upper (AB13MD, full D-G), lower, and constant-D."""
