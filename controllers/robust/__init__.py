"""Robust-control toolkit: LFT models, mu bounds, verified H-inf synthesis, D-K and D-G-K.

Built on SLICOT through slycot; see ``docs/robust-synthesis.md``. The toolkit stands alone:
it imports nothing of the rest of the project (``tests/controllers/robust/test_standalone.py``).
"""

from controllers.robust.errors import RobustControlError, RobustError, SynthesisError
from controllers.robust.mu.constant import ConstantDBound, constant_d_bound
from controllers.robust.mu.mussv import MuBounds, mussv
from controllers.robust.statespace.freqresp import default_grid, freqresp_batch
from controllers.robust.statespace.hygiene import (
    balance_minimize,
    balred,
    hinf_norm,
    is_stable,
    validate_ss,
)
from controllers.robust.structure.block_structure import Block, BlockStructure
from controllers.robust.synthesis.dgk import dgk
from controllers.robust.synthesis.hinf import HinfAttempt, HinfResult, hinfsyn_verified
from controllers.robust.synthesis.musyn import MusynIteration, MusynResult, musyn

__all__ = [
    "Block",
    "BlockStructure",
    "ConstantDBound",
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
    "constant_d_bound",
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
