"""Safety mechanisms: CBF-QP filters, the high-order CBF, the reference governor, anti-windup."""
