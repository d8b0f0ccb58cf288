"""JSON text of float tables, byte for byte as `json.dumps(table.tolist())` writes it, compiled with Numba.

failures.json holds every failed world's obstacles, and Python's float repr, the shortest decimal that
reads back as the same float64, costs about 0.5 µs a number for the 17 digits a float32 coordinate
widened to float64 needs (its correctly rounded digits take the slow big-number path of the C library
CPython uses): two thirds of the cost of writing the file. Here each number's shortest digits are found
with exact 128-bit integer arithmetic:

- x = M·2^E (M the 53-bit mantissa) is scaled to N = ⌊x·10^p⌋, the 19 leading digits of x's exact
  decimal value (M·5^p shifted by E + p, with a flag for the bits shifted out);
- the candidates are N correctly rounded (ties to even, as repr's last digit) to n = 17, 16, ...
  significant digits; a decimal d reads back as x iff it lies within half a unit in the last place of
  x, tested exactly as |d·10^p·2^(1−E−p) − 2·M·5^p| < 5^p (never equal here: a point halfway between
  two floats in this range has more than 17 digits); the shortest that reads back is Python's repr (the
  candidates that do are all n from some n* up, and the correctly rounded one is the nearest of its
  length);
- the text is laid out as repr does for 10^−4 ≤ |x| < 10^15: positional, with ".0" after an integer.

Anything else (zero's sign, |x| outside that range, a power of two, whose lower neighbour is nearer) is
left to Python: `tables_json` writes the world's table with json.
"""

from __future__ import annotations

import json
import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True)
DIGITS = 19  # N's digits: 17 (enough for any float64) and 2 to round them correctly
POW10 = np.array([10 ** i for i in range(DIGITS + 1)], np.uint64)
POW5 = np.array([5 ** i for i in range(24)], np.uint64)
LOW = np.uint64(0xFFFFFFFF)
LARGEST = 1e15  # the fast path's range: [1e-4, 1e15)
SMALLEST = 1e-4
MAX_CHARS = 25  # of one number: sign, 17 digits, "0.000" or ".0", the separator


@_jit
def _mul(a, b):
    """The 128-bit product of two uint64, as (high, low)."""
    a0, a1, b0, b1 = a & LOW, a >> np.uint64(32), b & LOW, b >> np.uint64(32)
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    middle = (p00 >> np.uint64(32)) + (p01 & LOW) + (p10 & LOW)
    return p11 + (p01 >> np.uint64(32)) + (p10 >> np.uint64(32)) + (middle >> np.uint64(32)), \
        (p00 & LOW) | (middle << np.uint64(32))


@_jit
def _shift_left(high, low, s):
    """(high, low) << s, for 0 ≤ s < 64 (no bit leaves the 128)."""
    if s == 0:
        return high, low
    return (high << np.uint64(s)) | (low >> np.uint64(64 - s)), low << np.uint64(s)


@_jit
def _less(ah, al, bh, bl):
    return ah < bh or (ah == bh and al < bl)


@_jit
def _reads_back(d, scale, xh, xl, half):
    """Whether decimal d·10^(−p) (d < 2^64; scale < 64) reads back as x: scaled by 2^scale as x was
    ((xh, xl)), its distance to x is under `half`."""
    dh, dl = _shift_left(np.uint64(0), d, scale)
    if _less(dh, dl, xh, xl):  # the gap, as 128 bits
        gh, gl = xh - dh - (np.uint64(1) if xl < dl else np.uint64(0)), xl - dl
    else:
        gh, gl = dh - xh - (np.uint64(1) if dl < xl else np.uint64(0)), dl - xl
    return gh == 0 and gl < half


@_jit
def _shortest(x, bits):
    """(digits, their count n, the decimal exponent of the first) of repr(x) for SMALLEST ≤ x < LARGEST
    (`bits`: x's as uint64), or n = 0 where this leaves x to Python."""
    fraction = bits & np.uint64((1 << 52) - 1)
    if fraction == 0:  # a power of two: its lower neighbour is nearer than its upper one
        return np.uint64(0), 0, 0
    mantissa = fraction | np.uint64(1 << 52)
    exponent = int((bits >> np.uint64(52)) & np.uint64(0x7FF)) - 1075  # x = mantissa · 2^exponent
    k = int(math.floor(math.log10(x)))  # the first digit's exponent (N's digit count checks it)
    p = DIGITS - 1 - k  # 3 ≤ p ≤ 23 in the fast path's range (23: log10 one low)
    s = exponent + p  # x·10^p = mantissa·5^p·2^s
    high, low = _mul(mantissa, POW5[p])
    xh, xl = _shift_left(high, low, 1)  # x and half its unit in the last place, scaled by
    half, scale = POW5[p], 1 - s  # 10^p·2^(1−s): 2·M·5^p and 5^p
    sticky = False  # N = ⌊x·10^p⌋ and whether bits were shifted out (−44 ≤ s ≤ 1 in that range)
    if s >= 0:
        n_value = _shift_left(high, low, s)[1]
    else:
        n_value = (low >> np.uint64(-s)) | (high << np.uint64(64 + s))
        sticky = (low & ((np.uint64(1) << np.uint64(-s)) - np.uint64(1))) != 0
    if not (POW10[DIGITS - 1] <= n_value < POW10[DIGITS]):  # log10 was off by one near a power of 10
        return np.uint64(0), 0, 0
    # 17 digits always read back; most numbers need 16 or 17, so 16 is tried first (constant divisors)
    best, count = _rounded(n_value, sticky, np.uint64(100)), 17
    for n in range(16, 0, -1):
        unit = np.uint64(1000) if n == 16 else POW10[DIGITS - n]
        q = _rounded(n_value, sticky, unit)
        if not _reads_back(q * unit, scale, xh, xl, half):
            break
        best, count = q, n
    if best >= POW10[count]:  # rounded up to a power of ten: here every power of ten is its own nearest
        return np.uint64(0), 0, 0  # float or above it, so this cannot read back as x; Python's, if it did
    while count > 1 and best % np.uint64(10) == 0:
        best //= np.uint64(10)
        count -= 1
    return best, count, k


@_jit
def _rounded(n_value, sticky, unit):
    """N (and its `sticky` bits) rounded to a multiple of `unit`, in units: ties to even, as repr's last
    digit."""
    q, r = n_value // unit, n_value % unit
    halfway = unit >> np.uint64(1)
    if r > halfway or (r == halfway and (sticky or q & np.uint64(1) == 1)):
        q += np.uint64(1)
    return q


@_jit
def _write(out, at, x, bits, text):
    """Write repr(x) at out[at:] (`bits`: x's as uint64; `text`: room for 17 digits), return the new
    end, or −1 if Python must."""
    if x == 0.0:
        if bits != 0:  # −0.0
            return -1
        out[at], out[at + 1], out[at + 2] = 48, 46, 48
        return at + 3
    magnitude = abs(x)
    if not (SMALLEST <= magnitude < LARGEST):
        return -1
    digits, n, k = _shortest(magnitude, bits)
    if n == 0:
        return -1
    for i in range(n - 1, -1, -1):
        text[i] = 48 + int(digits % np.uint64(10))
        digits //= np.uint64(10)
    if x < 0.0:
        out[at] = 45
        at += 1
    if k < 0:  # 0.000ddd
        out[at], out[at + 1] = 48, 46
        at += 2
        for _ in range(-k - 1):
            out[at] = 48
            at += 1
        for i in range(n):
            out[at] = text[i]
            at += 1
        return at
    for i in range(k + 1):  # the integer part, padded with zeros
        out[at] = text[i] if i < n else 48
        at += 1
    out[at] = 46
    at += 1
    if n <= k + 1:
        out[at] = 48
        return at + 1
    for i in range(k + 1, n):
        out[at] = text[i]
        at += 1
    return at


@_jit
def _tables(values, bits, counts):
    """The bytes of each table values[w, :counts[w]] as JSON nested lists, their starts, and whether
    each was written here (False: a number is Python's to write)."""
    worlds, rows, columns = values.shape
    out = np.empty(worlds * (rows * (columns * MAX_CHARS + 4) + 2), np.uint8)
    starts, written = np.empty(worlds + 1, np.int64), np.ones(worlds, np.bool_)
    text = np.empty(17, np.uint8)
    at = 0
    for w in range(worlds):
        starts[w] = at
        out[at] = 91
        at += 1
        for i in range(counts[w]):
            if i:
                out[at], out[at + 1] = 44, 32
                at += 2
            out[at] = 91
            at += 1
            for j in range(columns):
                if j:
                    out[at], out[at + 1] = 44, 32
                    at += 2
                end = _write(out, at, values[w, i, j], bits[w, i, j], text)
                if end < 0:
                    written[w] = False
                    end = at
                at = end
            out[at] = 93
            at += 1
        out[at] = 93
        at += 1
    starts[worlds] = at
    return out[:at], starts, written


def tables_json(values: np.ndarray, counts: np.ndarray) -> list[str]:
    """`json.dumps(values[w, :counts[w]].tolist())` for each w of a (W, N, C) float array."""
    values = np.ascontiguousarray(values, np.float64)
    counts = np.asarray(counts, np.int64)
    data, starts, written = _tables(values, values.view(np.uint64), counts)
    text = data.tobytes().decode("ascii")
    return [text[starts[w]:starts[w + 1]] if written[w] else json.dumps(values[w, :counts[w]].tolist())
            for w in range(len(counts))]
