"""Regimes: degradation per controller over regimes or a scenario axis, and the regime map."""
