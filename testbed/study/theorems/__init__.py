"""The paper's theorems against physics: Theorem 1's margin, Theorem 2's chattering, Corollary 1.

- :mod:`.reading`, :mod:`.exogenous`, :mod:`.margin`: eps_s, gamma_h and w_max of a stored
  DSA-mu design, and the practical margin eps_s w_max / sqrt(2 gamma_h);
- :mod:`.verdict`: the margin beside min h's Monte Carlo, rare-event estimate and worst case;
- :mod:`.chattering`: reversals of du/dt and high-frequency power of a command;
- :mod:`.impulse`, :mod:`.tracking_bound`: the L1 (peak-to-peak) bound of the tracking error;
- :mod:`.runs`: the short noise-free runs these read; :mod:`.record`: their plain data.

The reading of each symbol is in docs/theorems.md.
"""

from testbed.study.theorems.chattering import ChatterMeasure, chattering
from testbed.study.theorems.impulse import impulse_l1, peak_to_peak
from testbed.study.theorems.margin import PracticalMargin, practical_margin, theorem1_margin
from testbed.study.theorems.reading import DSA_DESIGNS, SafetyReading, read_design
from testbed.study.theorems.record import (
    campaign_min_h,
    falsifier_worst,
    margin_row,
    theorems_record,
    tracking_row,
)
from testbed.study.theorems.runs import chattering_runs, disturbance_response
from testbed.study.theorems.tracking_bound import TrackingBound, tracking_bound
from testbed.study.theorems.verdict import MarginVerdict, exceedance_summary, margin_verdict

__all__ = ["DSA_DESIGNS", "ChatterMeasure", "MarginVerdict", "PracticalMargin", "SafetyReading",
           "TrackingBound", "campaign_min_h", "chattering", "chattering_runs",
           "disturbance_response", "exceedance_summary", "falsifier_worst", "impulse_l1",
           "margin_row", "margin_verdict", "peak_to_peak", "practical_margin", "read_design",
           "theorem1_margin", "theorems_record", "tracking_bound", "tracking_row"]
