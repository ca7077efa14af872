"""Synthesis: verified H-infinity, mu-synthesis by D-K iteration, mixed mu by D-G-K."""
