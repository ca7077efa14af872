"""Synthesis for the arm: identification, uncertainty cover, plants, designs, analysis.

Identification runs the closed loop in MuJoCo; the D-K designs are written to
``controllers/synthesized/``.
"""
