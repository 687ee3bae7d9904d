"""The zigzag force chain, its input and output DOFs and the glass collision that the
response tests (test_response.py, test_response_mutants.py) share."""

from __future__ import annotations

from models.grain.contact import GLASS, collision
from models.grain.excitation import HalfSinePulse
from models.grain.structures import force_chain

ZIG = force_chain(8, contact_force_N=0.1, geometry="zigzag")
IN, OUT = (3, "x"), (5, "z")
COL = collision(radius_m=1e-3, material=GLASS, speed_m_s=0.05)
PULSE = HalfSinePulse(COL.duration_s, impulse_Ns=COL.impulse_Ns)
