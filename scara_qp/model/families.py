"""Scenario families: names such as `grid-16` or `random-5:seed=3` that stand for generated
scenarios. A family registers a pattern and a builder here; `scenario.read` resolves names
through this registry, so the scenario module never imports a generator."""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Family:
    """A family of generated scenarios. `build(match, src)` returns the raw scenario table for a
    name that `pattern` matched in full (src: the name, for error messages); `describe` is the
    phrase that lists the family in messages and `scara-qp list`."""

    name: str
    pattern: re.Pattern[str]
    build: Callable[[re.Match[str], str], dict[str, Any]]
    describe: str


FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    """Add a family to the registry under family.name (a later one of that name replaces it)."""
    FAMILIES[family.name] = family
    _built.cache_clear()
    return family


def resolve(spec: str) -> dict[str, Any] | None:
    """The raw table of the generated scenario a name stands for (a fresh copy), None if no
    family matches. Each name is generated once per process (a name gives the same scenario
    every time): a sweep reads every scenario before its worker processes fork, so they inherit
    them instead of generating each again for every run."""
    raw = _built(spec)
    return None if raw is None else copy.deepcopy(raw)


@functools.lru_cache(maxsize=4096)
def _built(spec: str) -> dict[str, Any] | None:
    for family in FAMILIES.values():
        match = family.pattern.fullmatch(spec)
        if match:
            return family.build(match, spec)
    return None


def describe() -> str:
    """Every registered family, for messages: 'line-N (N = 2..128), ...'."""
    return ", ".join(f.describe for f in FAMILIES.values())
