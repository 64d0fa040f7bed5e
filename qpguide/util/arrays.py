"""Array helpers shared across layers."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["sum_in_order"]


def sum_in_order(terms: NDArray[np.float64]) -> NDArray[np.float64]:
    """``terms[0] + terms[1] + ...`` along the first axis, left to right.

    ``np.sum`` sums a contiguous axis pairwise and another axis row by row,
    so the same numbers summed along different axes can differ in the last
    bit; the single run and the batch use this one order instead.
    """
    acc = terms[0]
    for row in terms[1:]:
        acc = acc + row
    return acc
