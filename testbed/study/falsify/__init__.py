"""Falsification: the worst case of a controller in its scenario's uncertainty box."""
