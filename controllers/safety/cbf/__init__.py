"""The CBF-QP safety filter: the filter, its batched form for N runs in lockstep, its QP."""
