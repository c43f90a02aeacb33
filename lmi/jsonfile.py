"""Strict JSON parsing for system and certificate files (standard library only).

Python's :mod:`json` silently keeps the last of duplicate keys, reads ``NaN`` and
``Infinity`` and turns a float literal beyond double range (``1e400``, or 400 digits) into
``inf``. In a file that states matrices, delays and bounds each of these would change what
the file says without a word, so :func:`parse_json` refuses them, naming the key or token
(``NaN``/``Infinity`` may instead be left to the caller's field validation).
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["parse_json"]


class _Refused(Exception):
    """Raised by the hooks; turned into the caller's error class by :func:`parse_json`."""


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"duplicate key {key!r} in one object (which one is meant?)")
        out[key] = value
    return out


def _float(token: str) -> float:
    v = float(token)
    if not math.isfinite(v):
        shown = token if len(token) <= 40 else f"{token[:20]}...{token[-10:]} ({len(token)} chars)"
        raise _Refused(f"number {shown} is beyond double range")
    return v


def _constant(token: str) -> Any:
    raise _Refused(f"non-finite number {token} (not valid JSON)")


def parse_json(
    text: str | bytes, path: str, error: type[ValueError], *, constants: bool = False
) -> Any:
    """Parse ``text`` strictly; any problem raises ``error("json", ...)`` naming ``path``.

    Parameters
    ----------
    text : str or bytes
        File contents (bytes are decoded as UTF-8).
    path : str
        File name, for the message.
    error : type
        An :class:`lmi.errors.LmiInputError` subclass (called as ``error(field, message)``).
    constants : bool
        Read ``NaN`` and ``Infinity`` (as floats) for the caller's validation to refuse by
        field name; False refuses them here.

    Returns
    -------
    Any
        The parsed document.
    """
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        hook = float if constants else _constant
        return json.loads(text, object_pairs_hook=_pairs, parse_float=_float,
                          parse_constant=hook)  # fmt: skip
    except _Refused as exc:
        raise error("json", f"{path}: {exc}") from None
    except (ValueError, RecursionError) as exc:
        # JSONDecodeError, UnicodeDecodeError and the int digit limit are ValueErrors
        what = "nesting too deep" if isinstance(exc, RecursionError) else str(exc)
        raise error("json", f"{path}: {what}") from None
