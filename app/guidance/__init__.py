"""The guidance types the study server offers, one module each (see :mod:`app.guidance.base`).

``get(name)`` is the type of a stored study (``study.guidance``); ``TYPES`` lists them in
the order the study form offers them. A type joins with :func:`register`: the built-in
ones (:mod:`~app.guidance.evaluative`, :mod:`~app.guidance.preference`) here, others from
plugin modules named in ``DUALGUIDE_GUIDANCE_PLUGINS`` (comma-separated module names, each
with a ``GUIDANCE`` type object). Those are imported the first time any process looks a
type up, so the server, the ``dualguide`` commands and the trial workers (forked from the
server's fork server, or started with its environment) know the same types. Nothing else
in the server names a type.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterator, Mapping

from app.core.errors import Invalid
from app.guidance import evaluative, preference
from app.guidance.base import ConditionPreset, GuidanceType, Key
from learners import catalog

#: The environment variable naming the plugin modules of guidance types.
PLUGINS_ENV = "DUALGUIDE_GUIDANCE_PLUGINS"
#: Clips one query may show (a stored query keeps ``clip_path`` and ``clip_path_b``).
MAX_CLIPS = 2


class GuidancePluginError(RuntimeError):
    """A plugin module of ``DUALGUIDE_GUIDANCE_PLUGINS`` cannot be imported or is no type."""


class Registry(Mapping[str, GuidanceType]):
    """The registered guidance types by name; the plugins are loaded on the first look."""

    def __init__(self) -> None:
        self._types: dict[str, GuidanceType] = {}
        self._plugins = "unloaded"  # -> "loading" -> "loaded" (again on a failed load)

    def _load(self) -> None:
        if self._plugins != "unloaded":
            return
        self._plugins = "loading"  # (a plugin that looks a type up meanwhile sees the rest)
        try:
            load_plugins(os.environ.get(PLUGINS_ENV, ""))
        except BaseException:
            self._plugins = "unloaded"  # the next look raises the same error
            raise
        self._plugins = "loaded"

    def __getitem__(self, name: str) -> GuidanceType:
        self._load()
        return self._types[name]

    def __iter__(self) -> Iterator[str]:
        self._load()
        return iter(list(self._types))

    def __len__(self) -> int:
        self._load()
        return len(self._types)


TYPES = Registry()


def register(kind: GuidanceType) -> GuidanceType:
    """Add ``kind`` to the types studies may use (its ``catalog_entry`` to the catalog, its
    ``template_folder`` to the pages' templates). The same object again is a no-op;
    ValueError for another type of a taken name, or one that declares no keys, keys that
    repeat, clips outside 1 to :data:`MAX_CLIPS`, or a plugin type with no ``catalog_entry`` (or one of another name).
    """
    known = TYPES._types.get(kind.name)
    if known is kind:
        return kind
    if known is not None:
        raise ValueError(f"guidance type {kind.name!r} is registered already")
    if not kind.keys or len({k.key for k in kind.keys}) != len(kind.keys):
        raise ValueError(f"guidance type {kind.name!r} needs keys, each a different one")
    if not 1 <= kind.clips <= MAX_CLIPS:
        raise ValueError(
            f"guidance type {kind.name!r} shows {kind.clips} clips; a query shows 1 to {MAX_CLIPS}"
        )
    entry = kind.catalog_entry
    if entry is None and kind.name not in catalog.ALGOS:
        raise ValueError(
            f"guidance type {kind.name!r} is not in learners.catalog: give it a catalog_entry"
        )
    if entry is not None:
        if entry.name != kind.name:
            raise ValueError(f"guidance type {kind.name!r} has the catalog entry of {entry.name!r}")
        catalog.register_guidance(entry)
    if kind.template_folder is not None:
        from app.deps import add_template_folder

        add_template_folder(kind.template_folder)
    TYPES._types[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a type that :func:`register` added with a ``catalog_entry`` (tests)."""
    kind = TYPES._types[name]
    if kind.catalog_entry is None:
        raise ValueError(f"guidance type {name!r} is built in")
    del TYPES._types[name]
    catalog.unregister_guidance(name)


def load_plugins(names: str) -> list[GuidanceType]:
    """Import the comma-separated plugin modules ``names`` and register each ``GUIDANCE``."""
    loaded = []
    for name in (n.strip() for n in names.split(",")):
        if not name:
            continue
        try:
            module = importlib.import_module(name)
        except ImportError as exc:
            raise GuidancePluginError(
                f"{PLUGINS_ENV}: cannot import guidance plugin {name!r}: {exc}"
            ) from exc
        kind = getattr(module, "GUIDANCE", None)
        if not isinstance(kind, GuidanceType):
            raise GuidancePluginError(
                f"{PLUGINS_ENV}: module {name!r} has no GUIDANCE (a GuidanceType object)"
            )
        loaded.append(register(kind))
    return loaded


def get(name: str) -> GuidanceType:
    """The guidance type called ``name`` (Invalid, a 422, for an unknown one)."""
    try:
        return TYPES[name]
    except KeyError:
        raise Invalid(f"unknown guidance type {name!r}; choose one of {', '.join(TYPES)}") from None


for _builtin in (evaluative.GUIDANCE, preference.GUIDANCE):
    register(_builtin)

__all__ = [
    "PLUGINS_ENV",
    "TYPES",
    "ConditionPreset",
    "GuidancePluginError",
    "GuidanceType",
    "Key",
    "get",
    "load_plugins",
    "register",
    "unregister",
]
