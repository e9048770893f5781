"""Name -> class registries, the package's extension points (docs/ARCHITECTURE.md).

Representations (``representations/base.py``) and architectures (``nn/architectures/base.py``)
each keep one :class:`Registry`; a plug-in is one file whose class carries
``@registry.register("name")``. The registry sets ``cls.name``, refuses a second class under a
name already taken (two files claiming one name is a packaging error, not an override), and
answers an unknown name with the list of known ones, so a typo on the command line is one line.

A plug-in that lives in a higher layer than its registry (the ``validated`` k criterion fits
models, so it sits in ``workflows`` above ``spectral``) is *declared* there by module name
(:meth:`Registry.declare`): the registry lists it and imports that module the first time the name
is asked for, so the library takes it from any caller, not only after the command line imported it.
"""
from __future__ import annotations

import importlib
from typing import Callable, Generic, Iterator, TypeVar

from .errors import SpectralMeshError

__all__ = ["Registry"]

T = TypeVar("T", bound=type)


class Registry(Generic[T]):
    """Classes of one kind (``kind`` is the word used in messages, e.g. "architecture")."""

    def __init__(self, kind: str):
        self.kind = kind
        self._classes: dict[str, T] = {}
        self._declared: dict[str, str] = {}  # name -> module that registers it when imported

    def register(self, name: str) -> Callable[[T], T]:
        """Class decorator: make ``cls`` available as ``self.get(name)``."""

        def deco(cls: T) -> T:
            if name in self._classes and self._classes[name] is not cls:
                raise SpectralMeshError(f"{self.kind} {name!r} registered twice")
            cls.name = name
            self._classes[name] = cls
            return cls

        return deco

    def declare(self, name: str, module: str) -> None:
        """Name a plug-in registered by ``module`` (imported on the first lookup of ``name``)."""
        self._declared[name] = module

    def _load(self, name: str) -> None:
        module = self._declared.get(name)
        if module is not None and name not in self._classes:
            importlib.import_module(module)
            if name not in self._classes:
                raise SpectralMeshError(f"{self.kind} {name!r}: {module} did not register it")

    def unregister(self, name: str) -> None:
        """Remove a plug-in (tests that register a throw-away class clean up with it)."""
        self._classes.pop(name, None)

    def names(self) -> list[str]:
        return sorted(set(self._classes) | set(self._declared))

    def get(self, name: str) -> T:
        """The class registered as ``name``; an unknown name is a one-line error listing the known ones."""
        self._load(name)
        if name not in self._classes:
            raise SpectralMeshError(f"unknown {self.kind} {name!r} (choose from {', '.join(self.names())})")
        return self._classes[name]

    def find(self, name: str) -> T | None:
        self._load(name)
        return self._classes.get(name)

    def __contains__(self, name: object) -> bool:
        return name in self._classes or name in self._declared

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())
