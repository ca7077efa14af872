"""The velocity-level designs: the servo loop identified, the D-K designs and ``dsa_mu_task``."""
