"""The paper's numbers (Tables II-V) and the fixed rules the claims ledger judges them by.

Units are those of the paper's tables, given per table below. The ledger
(:mod:`testbed.study.ledger`), the Markdown of the comparison and the report's tables all read
them from here.
"""

from __future__ import annotations

#: Relative tolerance of a value claim [-]: ours within 20 % of the paper's number.
VALUE_TOLERANCE = 0.20
#: Degradations closer than this [percentage points] count as a tie.
DEGRADATION_RESOLUTION = 1.0
#: Table II: collision, min h [m], safety violation.
PAPER_TABLE_II: dict[str, tuple[bool, float, bool]] = {
    "mu": (True, -0.0018, True), "mu_cbf": (False, 0.0060, False),
    "dsa_mu": (False, 0.0152, False)}
#: Table III: ||T_zw||_inf [-], mu peak [-], robust stability.
PAPER_TABLE_III: dict[str, tuple[float, float, str]] = {
    "mu": (1.19, 0.82, "Yes"), "mu_cbf": (0.96, 0.74, "Yes"), "dsa_mu": (0.74, 0.63, "Yes")}
#: Table IV: RMSE [m], max error [m], settling [s], degradation [%], robust stability.
PAPER_TABLE_IV: dict[str, tuple[float, float, float, float, str]] = {
    "ctc": (0.062, 0.128, 1.84, 52.3, "No"), "mpc": (0.0430, 0.089, 1.36, 38.6, "Marginal"),
    "hinf": (0.0340, 0.071, 1.21, 31.4, "Yes"), "mu": (0.0210, 0.046, 0.93, 24.8, "Yes"),
    "mu_cbf": (0.0123, 0.026, 0.76, 18.9, "Yes"), "dsa_mu": (0.0080, 0.018, 0.61, 8.9, "Yes")}
#: Table V: RMSE [m], min clearance [cm], CPU [ms], success [%] (other papers' methods).
PAPER_TABLE_V: dict[str, tuple[float, float, float, float]] = {
    "Zhang et al. [17]": (0.0260, 8.5, 0.81, 95.5),
    "McIlvanna et al. [18]": (0.0180, 8.6, 0.78, 94.8),
    "Dai et al. [19]": (0.0150, 8.4, 0.74, 96.2),
    "Li et al. [20]": (0.0124, 8.5, 0.72, 96.8),
    "Proposed DSA-mu": (0.0080, 8.0, 0.68, 98.9)}
#: Controllers with a safety mechanism (by construction, not by outcome).
SAFE_SET: tuple[str, ...] = ("mpc", "mu_cbf", "dsa_mu", "pd_cbf")
