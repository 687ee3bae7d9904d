"""The shared input checks of the models (models/_checks.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from models._checks import finite_array, in_range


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


@pytest.mark.parametrize(("closed", "ok", "bad"), [
    ("both", (0.0, 1.0), (-1e-12, 1 + 1e-12)), ("left", (0.0,), (1.0,)),
    ("right", (1.0,), (0.0,)), ("neither", (0.5,), (0.0, 1.0)),
])
def test_in_range_edges_follow_closed(closed, ok, bad):
    # the edges lo = 0 and hi = 1 are inside exactly when that side is closed
    for v in ok:
        assert in_range("x", v, 0.0, 1.0, closed=closed) == v
    for v in bad:
        with pytest.raises(ValueError, match=r"^x must lie in [\[(]0\.0, 1\.0[\])], got "):
            in_range("x", v, 0.0, 1.0, closed=closed)


def test_in_range_refuses_an_unknown_closed_word():
    # an unknown word used to mean "open at both ends" silently
    with pytest.raises(ValueError, match=r"^Unknown closed 'open', must be one of: both, left"):
        in_range("x", 0.5, 0.0, 1.0, closed="open")
