"""Plugin discovery and the registry of grippers, contact modes, completers and planners.

Plugins are found through the ``tactilekit`` entry-point group, the built-in ones
included, so every run exercises the mechanism third parties use. One plugin failing
to import, implementing a hook that does not exist, or registering a class that does
not implement its interface is recorded as *broken* (listed by ``tactilekit plugins
list`` and warned about) while every other plugin keeps working.

``TACTILEKIT_DISABLE_PLUGINS`` is a comma-separated list of names to block: an
entry-point name blocks that whole plugin, ``name`` or ``kind:name`` one registration.
"""

from __future__ import annotations

import importlib.metadata as md
import inspect
import os
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import pluggy

from . import hookspecs
from .errors import PluginError, UnknownNameError
from .interfaces import INTERFACES

ENTRY_POINT_GROUP = "tactilekit"
DISABLE_ENV = "TACTILEKIT_DISABLE_PLUGINS"

#: kind -> (hook name, label used in messages)
KINDS: dict[str, tuple[str, str]] = {
    "gripper": ("tactilekit_register_grippers", "gripper"),
    "contact_mode": ("tactilekit_register_contact_modes", "contact mode"),
    "completer": ("tactilekit_register_completers", "completer"),
    "planner": ("tactilekit_register_planners", "planner"),
}


@dataclass(frozen=True)
class Provider:
    """Where a plugin comes from."""

    plugin: str
    distribution: str | None = None
    version: str | None = None

    def __str__(self) -> str:
        dist = f" ({self.distribution} {self.version})" if self.distribution else ""
        return f"plugin {self.plugin!r}{dist}"


@dataclass(frozen=True)
class PluginEntry:
    """One registered gripper, contact mode, completer or planner."""

    kind: str
    name: str
    factory: Callable[..., Any]
    description: str
    aliases: tuple[str, ...]
    provider: Provider

    def create(self, **kwargs: Any) -> Any:
        """Instantiate, checking that a factory function returned the right kind."""
        obj = self.factory(**kwargs)
        iface = INTERFACES[self.kind]
        if not isinstance(obj, iface):
            raise PluginError(
                f"{KINDS[self.kind][1]} {self.name!r} from {self.provider} returned a"
                f" {type(obj).__name__}, not a tactilekit.interfaces.{iface.__name__}"
            )
        return obj

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "aliases": list(self.aliases),
            "description": self.description,
            "plugin": self.provider.plugin,
            "distribution": self.provider.distribution,
            "version": self.provider.version,
        }


@dataclass(frozen=True)
class BrokenPlugin:
    """A plugin, or one registration of it, that could not be used, and why."""

    provider: Provider
    error: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "plugin": self.provider.plugin,
            "distribution": self.provider.distribution,
            "version": self.provider.version,
            "error": self.error,
        }


def check_factory(kind: str, name: str, factory: Any) -> None:
    """Refuse a factory that cannot produce a working ``kind``.

    A class must subclass the kind's interface and implement every abstract method;
    any other callable is checked when it is called (:meth:`PluginEntry.create`).
    """
    iface = INTERFACES[kind]
    label = KINDS[kind][1]
    if inspect.isclass(factory):
        if not issubclass(factory, iface):
            raise PluginError(
                f"{label} {name!r}: {factory.__qualname__} does not subclass"
                f" tactilekit.interfaces.{iface.__name__}"
            )
        if inspect.isabstract(factory):
            missing = ", ".join(sorted(factory.__abstractmethods__))
            raise PluginError(
                f"{label} {name!r}: {factory.__qualname__} does not implement {missing}"
            )
    elif not callable(factory):
        raise PluginError(f"{label} {name!r}: factory {factory!r} is not callable")


def disabled_names(env: str | None = None) -> set[str]:
    raw = os.environ.get(DISABLE_ENV, "") if env is None else env
    return {part.strip() for part in raw.split(",") if part.strip()}


@dataclass
class Registry:
    """Every usable plugin entry by kind and name, and the broken ones."""

    entries: dict[str, dict[str, PluginEntry]] = field(
        default_factory=lambda: {k: {} for k in KINDS}
    )
    aliases: dict[str, dict[str, str]] = field(default_factory=lambda: {k: {} for k in KINDS})
    broken: list[BrokenPlugin] = field(default_factory=list)
    plugin_manager: pluggy.PluginManager | None = None

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def all(self) -> list[PluginEntry]:
        return [e for kind in KINDS for _, e in sorted(self.entries[kind].items())]

    def get(self, kind: str, name: str) -> PluginEntry:
        """The entry registered as ``name`` (or one of its aliases) for ``kind``."""
        if kind not in KINDS:
            raise UnknownNameError("plugin kind", kind, KINDS)
        table = self.entries[kind]
        key = name if name in table else self.aliases[kind].get(name)
        if key is None:
            known = [*table, *self.aliases[kind]]
            raise UnknownNameError(KINDS[kind][1], name, known)
        return table[key]

    def create(self, kind: str, name: str, **kwargs: Any) -> Any:
        return self.get(kind, name).create(**kwargs)

    def add(
        self,
        kind: str,
        name: str,
        factory: Any,
        description: str,
        aliases: Iterable[str],
        provider: Provider,
        disabled: set[str],
    ) -> None:
        """Register one entry; raise PluginError for a bad factory or a clash."""
        if not isinstance(name, str) or not name:
            raise PluginError(f"{KINDS[kind][1]} name must be a non-empty string, got {name!r}")
        if name in disabled or f"{kind}:{name}" in disabled:
            return
        check_factory(kind, name, factory)
        aliases = tuple(a for a in aliases if a != name)
        for key in (name, *aliases):
            clash = self.entries[kind].get(key) or self.entries[kind].get(
                self.aliases[kind].get(key, "")
            )
            if clash is not None:
                raise PluginError(
                    f"{KINDS[kind][1]} {key!r} from {provider} clashes with"
                    f" {clash.name!r} from {clash.provider}"
                )
        doc = description or (inspect.getdoc(factory) or "").split("\n")[0]
        self.entries[kind][name] = PluginEntry(kind, name, factory, doc, aliases, provider)
        for alias in aliases:
            self.aliases[kind][alias] = name


def _entry_points() -> list[md.EntryPoint]:
    # The same distribution can be visible twice (an editable install plus a stale
    # egg-info on sys.path); one entry point per (name, target) is enough.
    seen: dict[tuple[str, str], md.EntryPoint] = {}
    for ep in md.entry_points(group=ENTRY_POINT_GROUP):
        seen.setdefault((ep.name, ep.value), ep)
    return list(seen.values())


def _provider(ep: md.EntryPoint) -> Provider:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return Provider(ep.name)
    return Provider(ep.name, dist.metadata["Name"], dist.version)


def load_registry(
    plugins: Iterable[tuple[str, Any]] | None = None,
    *,
    entry_points: bool = True,
    disabled: Iterable[str] | None = None,
) -> Registry:
    """Discover plugins and build a :class:`Registry`.

    Parameters
    ----------
    plugins
        Extra ``(name, module_or_object)`` plugins to register beside the entry points
        (tests and scripts use this).
    entry_points
        Whether to load the ``tactilekit`` entry-point group.
    disabled
        Names to block; defaults to ``$TACTILEKIT_DISABLE_PLUGINS``.
    """
    blocked = disabled_names() if disabled is None else set(disabled)
    pm = pluggy.PluginManager("tactilekit")
    pm.add_hookspecs(hookspecs)
    registry = Registry(plugin_manager=pm)
    providers: dict[str, Provider] = {}

    def add_plugin(provider: Provider, load: Callable[[], Any]) -> None:
        if provider.plugin in blocked:
            return
        try:
            obj = load()
            pm.register(obj, name=provider.plugin)
        except Exception as exc:  # a broken plugin must not break the others
            registry.broken.append(BrokenPlugin(provider, _describe(exc)))
            return
        providers[provider.plugin] = provider
        for caller in pm.get_hookcallers(obj) or []:
            if caller.spec is None:
                registry.broken.append(
                    BrokenPlugin(provider, f"implements unknown hook {caller.name!r}")
                )

    if entry_points:
        for ep in _entry_points():
            add_plugin(_provider(ep), ep.load)
    for name, obj in plugins or ():
        add_plugin(Provider(name), lambda obj=obj: obj)

    for kind, (hook_name, _) in KINDS.items():
        # Call each implementation on its own so the register callback knows which
        # plugin is speaking (for clash messages) and one failure stays contained.
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            provider = providers[impl.plugin_name]

            def register(
                name: str,
                factory: Any,
                description: str = "",
                aliases: Iterable[str] = (),
                _kind: str = kind,
                _provider: Provider = provider,
            ) -> None:
                try:
                    registry.add(_kind, name, factory, description, aliases, _provider, blocked)
                except PluginError as exc:
                    registry.broken.append(BrokenPlugin(_provider, str(exc)))

            try:
                impl.function(register=register)
            except Exception as exc:
                registry.broken.append(BrokenPlugin(provider, f"{hook_name}: {_describe(exc)}"))
    return registry


def _describe(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}".rstrip(": ")


_REGISTRY: Registry | None = None


def get_registry() -> Registry:
    """The process-wide registry, loaded on first use; warns once about broken plugins."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = load_registry()
        for b in _REGISTRY.broken:
            warnings.warn(f"tactilekit: {b.provider} is broken: {b.error}", stacklevel=2)
    return _REGISTRY


def reset_registry() -> None:
    """Forget the loaded registry (after installing or disabling plugins)."""
    global _REGISTRY
    _REGISTRY = None


def create(kind: str, name: str, **kwargs: Any) -> Any:
    """Instantiate the ``kind`` plugin registered as ``name``."""
    return get_registry().create(kind, name, **kwargs)
