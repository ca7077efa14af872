"""Matched safety: every safety knob swept on the same seeds, beside the belief-aware ideal."""
