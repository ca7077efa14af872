"""Robust-control toolkit: LFT models, mu bounds, verified H-inf synthesis, D-K and D-G-K.

Built on SLICOT through slycot; see ``docs/robust-synthesis.md``. The toolkit stands alone:
it imports nothing of the rest of the project (``tests/robust/test_standalone.py``).
"""

from controllers.robust.blocks import Block, BlockStructure
from controllers.robust.dgk_synth import dgk
from controllers.robust.dk import MusynIteration, MusynResult, musyn
from controllers.robust.errors import RobustControlError, RobustError, SynthesisError
from controllers.robust.freqresp import default_grid, freqresp_batch
from controllers.robust.hinf import HinfAttempt, HinfResult, hinfsyn_verified
from controllers.robust.mu import MuBounds, mussv
from controllers.robust.ss_utils import (
    balance_minimize,
    balred,
    hinf_norm,
    is_stable,
    validate_ss,
)

__all__ = [
    "Block",
    "BlockStructure",
    "HinfAttempt",
    "HinfResult",
    "MuBounds",
    "MusynIteration",
    "MusynResult",
    "RobustControlError",
    "RobustError",
    "SynthesisError",
    "balance_minimize",
    "balred",
    "default_grid",
    "dgk",
    "freqresp_batch",
    "hinf_norm",
    "hinfsyn_verified",
    "is_stable",
    "musyn",
    "mussv",
    "validate_ss",
]
