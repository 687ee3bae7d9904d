"""The compiled STA/LTA passes of :mod:`aeproc.detection.stalta` (numba; imported on first use).

Each kernel reads one block of samples as stored (float32, float64 or integers: each
sample is widened to float64 in a register, no float64 copy of the block), carries its
state from block to block in ``st`` (a float64 array, slots ``S_*``) and, in the same
pass, applies ObsPy's ``trigger_onset`` on/off logic (:func:`_trigger`), checks that the
samples are finite and whether they all equal the first (zero-variance records).

The trigger logic (written out in each kernel) is ObsPy's ``trigger_onset``
(``max_len_delete=False``), sample by sample: a trigger ends at the last sample of its run
of ``cf ≥ thr_off`` or at ``on + max_len``; one starts at the first sample of a run of
``cf ≥ thr_on`` after the last one ended (a run cut at ``max_len`` does not restart until
``cf`` dips below ``thr_on``).

The arithmetic is ObsPy's, operation for operation, so the functions are ObsPy's bit for
bit on the same float64 values (tested):

- ``recursive``: ``recstalta.c`` (sample 0 skipped, ``sta = lta = 0`` at the start,
  ``sta ← c_s·x² + (1 − c_s)·sta``, ``cf = sta / lta``, zero on the first ``nlta`` samples);
- ``classic``: ``stalta.c`` (running sums ``sta += x_i² − x_{i−nsta}²``, ``lta`` likewise,
  ``cf = sta / lta · (nlta / nsta)``, zero on the first ``nlta − 1`` samples); the last
  ``nlta`` samples of the blocks before are carried in ``prev``;
- ``frozen``: the recursion of ``recursive`` from sample 0 with ``lta = 1e-300`` at the
  start, the LTA held from the sample after a trigger switches on to the sample at which it
  switches off, released after ``limit`` samples in a trigger. ``S_TINY`` records the first
  sample (from ``nlta`` on) whose LTA is below the smallest normal float64 (the seed
  ``1e-300`` decayed through a flat start of ~17.6 LTA lengths): the function is undefined
  there, whatever the blocks (a property of the samples, checked by the caller).

The state ``st`` is the whole of what a pass carries (with ``prev`` for ``classic``): a
pass started from a copy of the state after sample ``i`` of a record, on the samples from
``i``, continues the whole record's pass exactly (:class:`aeproc.detection.stalta.StaLtaState`).
"""

import numpy as np
from numba import njit

__all__ = ["classic", "frozen", "new_state", "recursive"]

# slots of the state array
S_STA, S_LTA, S_I, S_FTRIG, S_HELD = 0, 1, 2, 3, 4  # filters, next index, frozen trigger
S_TRIG, S_ON, S_ABOVE = 5, 6, 7  # trigger_onset: triggered, its on sample, cf ≥ thr_on before
S_X0, S_SAME, S_ACC, S_NPICK = 8, 9, 10, 11  # first sample, all equal to it, Σ cf, picks
S_TINY = 12  # frozen: the first sample whose LTA is subnormal (-1: none)
N_STATE = 13
#: the smallest normal float64: an LTA below it has lost its precision (``frozen``)
TINY = float(np.finfo(np.float64).tiny)


def new_state(lta0: float) -> np.ndarray:
    """A fresh state: filters at ``sta = 0``, ``lta = lta0``, nothing seen."""
    st = np.zeros(N_STATE)
    st[S_LTA] = lta0
    st[S_SAME] = 1.0
    st[S_TINY] = -1.0
    return st


# The kernels check nothing per sample beyond what the function needs: a NaN or inf sample
# makes the filters' state non-finite for good, an LTA of zero makes ``cf`` NaN, and both
# show in the block's ``Σ cf`` (``S_ACC``) and final state, after which the caller looks for
# the culprit (rare path). ``S_SAME`` stays 1 while every sample equals the first.
@njit(cache=True, nogil=True, error_model="numpy")
def recursive(x, cf, st, picks, nsta, nlta, thr_on, thr_off, max_len):  # pragma: no cover
    """ObsPy's recursive STA/LTA over block ``x``; ``cf`` (length 0: not stored), picks."""
    csta, clta = 1.0 / nsta, 1.0 / nlta
    sta, lta, i0 = st[S_STA], st[S_LTA], np.int64(st[S_I])
    trig, on, above = st[S_TRIG] != 0.0, np.int64(st[S_ON]), st[S_ABOVE] != 0.0
    m = x.shape[0]
    if i0 == 0 and m:
        st[S_X0] = np.float64(x[0])
    x0, same, acc, npk = st[S_X0], st[S_SAME] != 0.0, 0.0, 0
    store = cf.shape[0] > 0
    head = min(max(nlta - i0, 0), m)  # cf = 0 on the first nlta samples: no trigger there
    for k in range(head):
        v = np.float64(x[k])
        same = same and v == x0
        if i0 + k > 0:  # ObsPy starts at sample 1
            sq = v * v
            sta = csta * sq + (1 - csta) * sta
            lta = clta * sq + (1 - clta) * lta
        if store:
            cf[k] = 0.0
    for k in range(head, m):
        v = np.float64(x[k])
        same = same and v == x0
        sq = v * v
        sta = csta * sq + (1 - csta) * sta
        lta = clta * sq + (1 - clta) * lta
        c = sta / lta
        acc += c
        if store:
            cf[k] = c
        i = i0 + k
        # ObsPy's trigger_onset, sequentially (written out: a helper costs 2.5x here)
        a = c >= thr_on
        if trig:
            if c < thr_off or i - on > max_len:
                picks[npk, 0] = on
                picks[npk, 1] = i - 1 if c < thr_off else on + max_len
                npk += 1
                trig = a and not above  # a run of cf >= thr_on may start where max_len cut
                on = i
        elif a and not above:
            trig = True
            on = i
        above = a
    st[S_STA], st[S_LTA], st[S_I] = sta, lta, i0 + m
    st[S_TRIG], st[S_ON], st[S_ABOVE] = trig, on, above
    st[S_SAME], st[S_ACC], st[S_NPICK] = same, acc, npk


@njit(cache=True, nogil=True, error_model="numpy")
def frozen(x, cf, st, picks, nsta, nlta, thr_on, thr_off, max_len, limit):  # pragma: no cover
    """The recursive STA/LTA with the LTA frozen during triggers; as :func:`recursive`."""
    csta, clta = 1.0 / nsta, 1.0 / nlta
    sta, lta, i0 = st[S_STA], st[S_LTA], np.int64(st[S_I])
    ftrig, held, tiny_at = st[S_FTRIG], st[S_HELD], st[S_TINY]
    trig, on, above = st[S_TRIG] != 0.0, np.int64(st[S_ON]), st[S_ABOVE] != 0.0
    m = x.shape[0]
    if i0 == 0 and m:
        st[S_X0] = np.float64(x[0])
    x0, same, acc, npk = st[S_X0], st[S_SAME] != 0.0, 0.0, 0
    store = cf.shape[0] > 0
    head = min(max(nlta - i0, 0), m)  # cf = 0: the LTA is never frozen there
    for k in range(head):
        v = np.float64(x[k])
        same = same and v == x0
        sq = v * v
        sta = csta * sq + (1.0 - csta) * sta
        lta = clta * sq + (1.0 - clta) * lta
        if store:
            cf[k] = 0.0
    for k in range(head, m):
        v = np.float64(x[k])
        same = same and v == x0
        sq = v * v
        sta = csta * sq + (1.0 - csta) * sta
        if ftrig == 0.0 or held >= limit:
            lta = clta * sq + (1.0 - clta) * lta
        i = i0 + k
        if lta < TINY and tiny_at < 0.0:
            tiny_at = i
        c = sta / lta
        if ftrig == 0.0:
            if c >= thr_on:
                ftrig, held = 1.0, 0.0
        elif c < thr_off:
            ftrig = 0.0
        else:
            held += 1.0
        acc += c
        if store:
            cf[k] = c
        a = c >= thr_on  # trigger_onset, as in recursive()
        if trig:
            if c < thr_off or i - on > max_len:
                picks[npk, 0] = on
                picks[npk, 1] = i - 1 if c < thr_off else on + max_len
                npk += 1
                trig = a and not above
                on = i
        elif a and not above:
            trig = True
            on = i
        above = a
    st[S_STA], st[S_LTA], st[S_I] = sta, lta, i0 + m
    st[S_FTRIG], st[S_HELD], st[S_TINY] = ftrig, held, tiny_at
    st[S_TRIG], st[S_ON], st[S_ABOVE] = trig, on, above
    st[S_SAME], st[S_ACC], st[S_NPICK] = same, acc, npk


@njit(cache=True, nogil=True, error_model="numpy")
def classic(x, cf, st, picks, prev, nsta, nlta, thr_on, thr_off, max_len):  # pragma: no cover
    """ObsPy's classic STA/LTA over block ``x``; ``prev``: the ``nlta`` samples before it."""
    frac = nlta / nsta
    sta, lta, i0 = st[S_STA], st[S_LTA], np.int64(st[S_I])
    trig, on, above = st[S_TRIG] != 0.0, np.int64(st[S_ON]), st[S_ABOVE] != 0.0
    m = x.shape[0]
    if i0 == 0 and m:
        st[S_X0] = np.float64(x[0])
    x0, same, acc, npk = st[S_X0], st[S_SAME] != 0.0, 0.0, 0
    store = cf.shape[0] > 0
    for k in range(m):
        v = np.float64(x[k])
        same = same and v == x0
        i = i0 + k
        sq = v * v
        c = 0.0
        if i < nsta:
            sta += sq
            if i == nsta - 1:
                lta = sta
        else:
            j = k - nsta
            u = np.float64(x[j]) if j >= 0 else prev[nlta + j]
            if i < nlta:
                lta += sq
            else:
                j = k - nlta
                w = np.float64(x[j]) if j >= 0 else prev[nlta + j]
                lta += sq - w * w
            sta += sq - u * u
        if i >= nlta - 1:
            c = sta / lta * frac
            acc += c
        if store:
            cf[k] = c
        a = c >= thr_on  # trigger_onset, as in recursive()
        if trig:
            if c < thr_off or i - on > max_len:
                picks[npk, 0] = on
                picks[npk, 1] = i - 1 if c < thr_off else on + max_len
                npk += 1
                trig = a and not above
                on = i
        elif a and not above:
            trig = True
            on = i
        above = a
    if m >= nlta:  # the last nlta samples seen, for the next block
        for j in range(nlta):
            prev[j] = np.float64(x[m - nlta + j])
    else:
        for j in range(nlta - m):
            prev[j] = prev[j + m]
        for j in range(m):
            prev[nlta - m + j] = np.float64(x[j])
    st[S_STA], st[S_LTA], st[S_I] = sta, lta, i0 + m
    st[S_TRIG], st[S_ON], st[S_ABOVE] = trig, on, above
    st[S_SAME], st[S_ACC], st[S_NPICK] = same, acc, npk
