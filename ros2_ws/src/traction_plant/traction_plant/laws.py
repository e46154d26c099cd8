"""The contact laws by name, and the kernel's evaluation paths by id.

Two tables, both read by everything else:

* :data:`KERNELS`: the compiled evaluation paths of core.py (none, parametric, Polach, table).
  A law's ``pack()`` writes the id of one of them in its vector's first slot; core.py takes its
  ``LAW_*`` constants from here. A law whose mu(lambda) one of these paths computes (every
  piecewise-linear law is a table) needs no kernel change.
* the named laws: the one name a scenario, the plant node's ``contact.*.laws`` parameter and
  the analysis tools use (``group1_good`` .. ``group3_poor``, ``polach_dry``, ``polach_wet``,
  ``none``), plus name families such as ``table:PATH.csv`` (a prefix and an argument).
  Adding a law is a factory plus one :func:`register_law` (or :func:`register_law_family`)
  call (docs/adding_a_controller.md, section "Adding a contact law").

This module imports neither numba nor the law classes, so core.py can read it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

KERNELS = ("none", "parametric", "polach", "table")
"""Kernel evaluation paths; a path's id is its index."""


def kernel_id(kernel: str) -> int:
    """The integer id core.py dispatches on for evaluation path ``kernel``."""
    if kernel not in KERNELS:
        raise ValueError(f"contact kernel = {kernel!r}: must be one of {', '.join(KERNELS)}")
    return KERNELS.index(kernel)


_LAWS: dict[str, tuple[Callable[[], Any], str]] = {}
_FAMILIES: dict[str, tuple[Callable[[str], Any], str]] = {}


def register_law(
    name: str, factory: Callable[[], Any], description: str = "", replace: bool = False
) -> None:
    """Make ``factory()`` (a ContactLaw) available as ``name``."""
    if not name or ":" in name:
        raise ValueError(f"contact law name = {name!r}: must be non-empty and have no ':'")
    if name in _LAWS and not replace:
        raise ValueError(f"contact law {name!r}: already registered")
    _LAWS[name] = (factory, description)


def register_law_family(
    prefix: str, factory: Callable[[str], Any], description: str = "", replace: bool = False
) -> None:
    """Make ``factory(ARG)`` available as ``prefix:ARG`` (e.g. table:PATH.csv)."""
    if not prefix.isidentifier():
        raise ValueError(f"contact law family = {prefix!r}: must be an identifier")
    if prefix in _FAMILIES and not replace:
        raise ValueError(f"contact law family {prefix!r}: already registered")
    _FAMILIES[prefix] = (factory, description)


def unregister_law(name: str) -> None:
    """Remove a law or (with a trailing ':') a family; tests clean up with this."""
    if name.endswith(":"):
        _FAMILIES.pop(name[:-1], None)
    else:
        _LAWS.pop(name, None)


def law_names() -> tuple[str, ...]:
    """The registered names (families as ``prefix:``), in registration order."""
    return (*_LAWS, *(f"{p}:" for p in _FAMILIES))


def is_law_name(name: str) -> bool:
    """True for a registered name or ``prefix:ARG`` of a registered family (ARG not checked)."""
    if name in _LAWS:
        return True
    prefix, sep, arg = name.partition(":")
    return bool(sep and arg) and prefix in _FAMILIES


def describe_names() -> str:
    """The known names for an error message."""
    families = [f"{p}:{d or 'ARG'}" for p, (_, d) in _FAMILIES.items()]
    return ", ".join([*_LAWS, *families])


def law_by_name(name: str) -> Any:
    """The ContactLaw registered as ``name`` (or ``prefix:ARG``); unknown names are a one-line
    error listing the known ones."""
    if name in _LAWS:
        return _LAWS[name][0]()
    prefix, sep, arg = name.partition(":")
    if sep and arg and prefix in _FAMILIES:
        return _FAMILIES[prefix][0](arg)
    raise ValueError(f"contact law name = {name!r}: must be one of {describe_names()}")
