"""Matched safety at a stated violation level: the decisive study of the main job."""
