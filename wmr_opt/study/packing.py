"""Long lists of numbers in a stored result, packed as binary inside its JSON.

A Monte Carlo chunk's result holds a few dozen lists of one value per sample (its metrics,
its drawn plants). As JSON text every number is written and parsed one by one: for the
300 k samples of a certification that was seconds of the driver's time at every commit and
2.3 s at every read of the whole study. :func:`pack` writes each list of at least
:data:`MIN_PACKED` floats (or booleans) as ``{"$f64": base64}`` (``{"$bool": ...}``): the
IEEE 754 doubles themselves, little-endian, so every value, NaN and the infinities included,
comes back bit for bit; :func:`unpack` turns them back into lists. Anything else is left as
it is, and a result stored before packing existed reads unchanged.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

#: Shortest list packed (shorter ones stay JSON numbers).
MIN_PACKED = 16
_F64, _BOOL, _COLS = "$f64", "$bool", "$cols"


def _floats(values: list) -> bool:
    return all(type(v) is float for v in values)


def _packed_list(values: list) -> dict[str, Any] | None:
    if not values:
        return None
    first = values[0]
    if type(first) is list and first and all(
            type(row) is list and len(row) == len(first) and _floats(row) for row in values):
        if len(values) * len(first) < MIN_PACKED:  # rows of floats, as a table
            return None
        table = np.array(values, dtype="<f8")
        return {_F64: base64.b64encode(table.tobytes()).decode(), _COLS: len(first)}
    if len(values) < MIN_PACKED:
        return None
    if type(first) is bool and all(type(v) is bool for v in values):
        return {_BOOL: base64.b64encode(np.array(values, dtype=np.uint8).tobytes()).decode()}
    if _floats(values):
        return {_F64: base64.b64encode(np.array(values, dtype="<f8").tobytes()).decode()}
    return None


def pack(value: Any) -> Any:
    """``value`` with every long list of floats or booleans packed (a new object).

    Parameters
    ----------
    value : object
        A JSON-ready value: dicts with string keys, lists, numbers, strings, None.

    Returns
    -------
    object
        The same structure; lists of at least :data:`MIN_PACKED` floats (all ``float``) or
        booleans (all ``bool``) replaced by a dict holding their bytes, and lists of
        equally long lists of floats (a table, at least :data:`MIN_PACKED` values) by one
        holding the table's bytes row by row and its number of columns.
    """
    if isinstance(value, dict):
        return {k: pack(v) for k, v in value.items()}
    if isinstance(value, list):
        packed = _packed_list(value)
        return packed if packed is not None else [pack(v) for v in value]
    return value


def unpack(value: Any) -> Any:
    """The inverse of :func:`pack` (in place for dicts and lists; returns the value)."""
    if isinstance(value, dict):
        if _F64 in value and set(value) <= {_F64, _COLS}:
            data = np.frombuffer(base64.b64decode(value[_F64]), dtype="<f8")
            return (data.reshape(-1, value[_COLS]) if _COLS in value else data).tolist()
        if _BOOL in value and len(value) == 1:
            return (np.frombuffer(base64.b64decode(value[_BOOL]), dtype=np.uint8) != 0
                    ).tolist()
        for k, v in value.items():
            value[k] = unpack(v)
        return value
    if isinstance(value, list):
        for i, v in enumerate(value):
            if isinstance(v, (dict, list)):
                value[i] = unpack(v)
        return value
    return value
