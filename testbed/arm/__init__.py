"""The arm: kinematics and the barrier, the reference, the nominal model and the MJCF assets.

No scenarios, no rendering, no environment variables set at import: controllers may use it.
"""
