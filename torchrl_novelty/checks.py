"""Argument checks of the library's constructors, each with one message naming the bad value."""

from __future__ import annotations

__all__ = ["check_layer_sizes", "check_positive_int"]


def check_positive_int(name: str, value: object) -> int:
    """``value`` if it is an integer >= 1 (not a bool), else a ``ValueError`` naming ``name``.

    Example:
        >>> check_positive_int("n_features", 4)
        4
    """
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
    return value


def check_layer_sizes(name: str, value: object, allow_empty: bool = False) -> tuple[int, ...]:
    """``value`` as a tuple of layer widths, each an integer >= 1, else a ``ValueError`` naming ``name``.

    Example:
        >>> check_layer_sizes("hidden", [64, 32])
        (64, 32)
        >>> check_layer_sizes("hidden", 64)
        Traceback (most recent call last):
        ...
        ValueError: hidden must be a non-empty sequence of layer widths, e.g. (64, 64); got 64
    """
    try:
        sizes = tuple(value)
    except TypeError:
        sizes = None
    if sizes is None or isinstance(value, str) or not (sizes or allow_empty):
        kind = "sequence" if allow_empty else "non-empty sequence"
        raise ValueError(f"{name} must be a {kind} of layer widths, e.g. (64, 64); got {value!r}")
    for size in sizes:
        check_positive_int(f"every width in {name}", size)
    return sizes
