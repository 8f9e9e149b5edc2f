"""The backend registry: spec strings NAME[:key=value,...] to Backend instances.

Every list of backends (CLI, README, sweeps) comes from REGISTRY, filled by the backend modules
as they are imported (`backends/__init__` imports them all) and by plugins (the entry-point
group `scara_qp.backends`, loaded on first use: registered()), and FACTORIES (qpsolvers:SOLVER).
"""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Callable
from dataclasses import dataclass

from ..core.errors import BackendError
from ..core.plugins import BACKENDS, load_group
from .base import Backend

REGISTRY: dict[str, type[Backend]] = {}


@dataclass(frozen=True)
class Factory:
    """Backends named PREFIX:ARG, made on demand: make(ARG) returns the class (qpsolvers:SOLVER);
    describe lists them in messages."""

    prefix: str
    make: Callable[[str], type[Backend]]
    describe: str


FACTORIES: dict[str, Factory] = {}


def register(cls: type[Backend]) -> type[Backend]:
    """Class decorator: add a Backend subclass to the registry under cls.name (a name already
    taken is a ValueError: a plugin cannot replace a backend of the suite)."""
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise TypeError(f"{cls!r} is not a scara_qp.Backend subclass")
    if not isinstance(getattr(cls, "name", None), str) or not cls.name:
        raise TypeError(f"{cls.__name__} sets no name (a class attribute, its spec name)")
    if REGISTRY.get(cls.name, cls) is not cls:
        raise ValueError(f"backend name {cls.name!r} is taken by {REGISTRY[cls.name].__module__}")
    REGISTRY[cls.name] = cls
    return cls


def _add_plugin(name: str, obj: object) -> None:
    """An entry point of `scara_qp.backends`: a Backend subclass, a Factory, or a module that
    registered its backends when imported."""
    if isinstance(obj, Factory):
        register_factory(obj)
    elif not isinstance(obj, types.ModuleType):
        register(obj)  # type: ignore[arg-type]


def registered() -> dict[str, type[Backend]]:
    """Every registered backend, the plugins' included (REGISTRY after loading them)."""
    load_group(BACKENDS, _add_plugin)
    return REGISTRY


def register_factory(factory: Factory) -> Factory:
    """Add a family of PREFIX:ARG backends (the spec parser keeps PREFIX:ARG as one name)."""
    FACTORIES[factory.prefix] = factory
    return factory


def installed(cls: type[Backend]) -> bool:
    """Whether the solver package a backend needs can be imported."""
    return cls.package is None or importlib.util.find_spec(cls.package) is not None


def available() -> list[str]:
    """Registered backends whose solver package is installed, in registry order."""
    return [name for name, cls in registered().items() if installed(cls)]


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """'name:k=v,k=v' -> (name, {k: v}). 'qpsolvers:SOLVER[:opts]' keeps SOLVER in the name."""
    registered()  # a plugin's factory prefix is known before the spec is split
    head, _, rest = spec.strip().partition(":")
    if head in FACTORIES and rest:
        solver, _, rest = rest.partition(":")
        head = f"{head}:{solver}"
    opts: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise BackendError(f"{spec}: option {item!r} must look like key=value")
        if key.strip() in opts:
            raise BackendError(f"{spec}: option {key.strip()!r} is given twice")
        opts[key.strip()] = value.strip()
    return head, opts


def make_backend(spec: str, **overrides: object) -> Backend:
    """Create the backend a spec names; overrides (already typed) win over the spec's options."""
    name, raw = parse_spec(spec)
    prefix, _, rest = name.partition(":")
    if rest and prefix in FACTORIES:
        cls = FACTORIES[prefix].make(rest)
    elif name in REGISTRY:
        cls = REGISTRY[name]
    else:
        families = "".join(f", {f.describe}" for f in FACTORIES.values())
        raise BackendError(
            f"unknown backend {name!r}; available: {', '.join(available())}{families}"
        )
    if not installed(cls):
        raise BackendError(
            f"backend {cls.name} needs the Python package {cls.package}: "
            f"pip install 'scara-qp[all-solvers]' (or pip install {cls.package})"
        )
    opts = {}
    for key, text in raw.items():
        if key not in cls.options:
            allowed = ", ".join(cls.options) or "none"
            raise BackendError(f"{cls.name}: unknown option {key!r}; options: {allowed}")
        opts[key] = cls.options[key].parse(text, cls.name, key)
    unknown = set(overrides) - set(cls.options)
    if unknown:
        raise BackendError(f"{cls.name}: unknown option {sorted(unknown)[0]!r}")
    return cls(**(opts | overrides))
