"""The shared input checks of the models (models/_checks.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from models._checks import finite_array


@pytest.mark.parametrize(("value", "shown"),
                         [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_a_non_finite_value_is_shown_as_a_plain_number(value, shown):
    # the message shows the value as a user wrote it, not numpy's repr (np.float64(nan))
    msg = f"forces_N holds a non-finite value at flat index 2: {shown}"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        finite_array("forces_N", [1.0, 2.0, value])


def test_complex_arrays_keep_their_value_in_the_message():
    msg = "h holds a non-finite value at flat index 1: (nan+0j)"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        finite_array("h", [1 + 0j, complex(np.nan, 0)], dtype=complex)
