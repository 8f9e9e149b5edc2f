"""Scenario families: names such as `grid-16` or `random-5:seed=3` that stand for generated
scenarios. A family registers a pattern and a builder here; `scenario.read` resolves names
through this registry, so the scenario module never imports a generator. Plugins add families
through the entry-point group `scara_qp.families` (each entry point a Family), loaded on first
use (registered())."""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..core.plugins import FAMILIES as GROUP
from ..core.plugins import load_group


@dataclass(frozen=True)
class Family:
    """A family of generated scenarios. `build(match, src)` returns the raw scenario table for a
    name that `pattern` matched in full (src: the name, for error messages); `describe` is the
    phrase that lists the family in messages and `scara-qp list`; `spell(match)` is the name's
    one spelling (random-05:seed=03 and random-5:seed=3 are one scenario, so one run key). A
    family that sweeps can draw populations from names its members `NAME-N:seed=S` (pattern
    matches them) and gives the robot counts N it takes, `robots` = (min, max); None: no
    populations."""

    name: str
    pattern: re.Pattern[str]
    build: Callable[[re.Match[str], str], dict[str, Any]]
    describe: str
    spell: Callable[[re.Match[str]], str]
    robots: tuple[int, int] | None = None

    def member(self, n: int, seed: int) -> str:
        """The name of population member N = n, seed S = seed."""
        return f"{self.name}-{n}:seed={seed}"


FAMILIES: dict[str, Family] = {}


def register_family(family: Family) -> Family:
    """Add a family to the registry under family.name (a later one of that name replaces it)."""
    if not isinstance(family, Family):
        raise TypeError(f"{family!r} is not a scara_qp.Family")
    FAMILIES[family.name] = family
    _built.cache_clear()
    return family


def _add_plugin(name: str, family: object) -> None:
    """An entry point of `scara_qp.families`: a Family; a plugin cannot replace one of ours."""
    if isinstance(family, Family) and family.name in FAMILIES:
        raise ValueError(f"family name {family.name!r} is taken")
    register_family(family)  # type: ignore[arg-type]


def registered() -> dict[str, Family]:
    """Every registered family, the plugins' included (FAMILIES after loading them)."""
    load_group(GROUP, _add_plugin)
    return FAMILIES


def resolve(spec: str) -> dict[str, Any] | None:
    """The raw table of the generated scenario a name stands for (a fresh copy), None if no
    family matches. Each name is generated once per process (a name gives the same scenario
    every time), so a sweep's process and each of its pool workers generate a scenario at most
    once, not once a run."""
    raw = _built(spec)
    return None if raw is None else copy.deepcopy(raw)


@functools.lru_cache(maxsize=4096)
def _built(spec: str) -> dict[str, Any] | None:
    for family in registered().values():
        match = family.pattern.fullmatch(spec)
        if match:
            return family.build(match, spec)
    return None


def canonical(spec: str) -> str:
    """The one spelling of a family's name (spec itself if no family matches)."""
    for family in registered().values():
        match = family.pattern.fullmatch(spec)
        if match:
            return family.spell(match)
    return spec


def describe() -> str:
    """Every registered family, for messages: 'line-N (N = 2..128), ...'."""
    return ", ".join(f.describe for f in registered().values())
