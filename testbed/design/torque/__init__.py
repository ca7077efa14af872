"""The torque-level designs: through the nominal inverse dynamics, the two-part cover, D-G-K."""
