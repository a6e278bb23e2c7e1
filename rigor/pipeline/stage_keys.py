"""Unit keys from what each stage declares it reads (house style: never a list kept by hand elsewhere).

A stage declares ``VERSION`` (bump it when its algorithm changes its output) and ``CONFIG_SECTIONS`` (the
names of the :class:`~rigor.config.RigorConfig` sections it reads). Method stages declare both at the top of
their module in ``rigor/method/``; the backend stages (predict, joint, describe) and evaluate declare a
:class:`StageDecl` in their unit module. :func:`unit_key` builds the content key from the declaration, and
:func:`stage_config` hands the stage exactly the sections it declares: the section itself for a one-section
stage, else a :class:`ConfigView` on which any other section raises, so a stage that starts reading a new
section fails until it declares it (and then its key covers the new section by itself).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

from rigor.config import RigorConfig
from rigor.config.base import Section, key_dump
from rigor.errors import RigorError
from rigor.io.store import make_key


class UndeclaredSectionError(RigorError):
    """A stage read a config section that its ``CONFIG_SECTIONS`` does not declare."""


@dataclass(frozen=True)
class StageDecl:
    """What one stage's unit key covers: its code ``version`` and the config ``sections`` it reads;
    ``owner`` names where the declaration lives (for error messages)."""

    version: str
    sections: tuple[str, ...]
    owner: str = ""

    @staticmethod
    def of(stage: "StageDecl | ModuleType") -> "StageDecl":
        """The declaration of a stage module (its ``VERSION`` and ``CONFIG_SECTIONS``) or ``stage`` itself."""
        if isinstance(stage, StageDecl):
            return stage
        try:
            return StageDecl(str(stage.VERSION), tuple(stage.CONFIG_SECTIONS), stage.__name__)
        except AttributeError:
            raise RigorError(f"{stage.__name__} declares no VERSION / CONFIG_SECTIONS; add both at the top of "
                             "the module (see rigor/pipeline/stage_keys.py)") from None

    def plus(self, *sections: str) -> "StageDecl":
        """This declaration with more sections (a unit that also runs a backend, e.g. render + masker)."""
        return StageDecl(self.version, self.sections + tuple(s for s in sections if s not in self.sections),
                         self.owner)


class ConfigView:
    """A :class:`RigorConfig` restricted to the sections ``decl`` declares: reading any other attribute
    raises :class:`UndeclaredSectionError`."""

    __slots__ = ("_cfg", "_decl")

    def __init__(self, cfg: RigorConfig, decl: StageDecl) -> None:
        object.__setattr__(self, "_cfg", cfg)
        object.__setattr__(self, "_decl", decl)

    def __getattr__(self, name: str):
        decl = object.__getattribute__(self, "_decl")
        if name in decl.sections:
            return getattr(object.__getattribute__(self, "_cfg"), name)
        raise UndeclaredSectionError(
            f"{decl.owner or 'a stage'} read config section {name!r}, which its CONFIG_SECTIONS "
            f"{list(decl.sections)} does not declare; add it there (the unit key then covers it)")

    def __setattr__(self, name: str, value) -> None:
        raise UndeclaredSectionError("a stage's config view is read-only")

    def __repr__(self) -> str:
        return f"ConfigView({list(object.__getattribute__(self, '_decl').sections)})"


def _section(cfg: RigorConfig, name: str, decl: StageDecl) -> Section:
    value = getattr(cfg, name, None) if name in RigorConfig.model_fields else None
    if not isinstance(value, Section):
        raise RigorError(f"{decl.owner or 'a stage'} declares config section {name!r}, which RigorConfig does "
                         f"not have; use one of {[n for n in RigorConfig.model_fields if n != 'preset']}")
    return value


def stage_config(cfg: RigorConfig, stage: StageDecl | ModuleType) -> Section | ConfigView:
    """The config to hand a stage: its one declared section, or a :class:`ConfigView` of several."""
    decl = StageDecl.of(stage)
    for name in decl.sections:
        _section(cfg, name, decl)
    if len(decl.sections) == 1:
        return getattr(cfg, decl.sections[0])
    return ConfigView(cfg, decl)


def unit_key(name: str, stage: StageDecl | ModuleType, cfg: RigorConfig, backend: dict | None,
             inputs: list[str], extra: dict | None = None) -> str:
    """Content key of one unit of stage ``name`` (e.g. ``"align"``).

    Args:
        name: the stage name the key is made for (``make_key``'s ``stage``).
        stage: the stage's module (``VERSION``, ``CONFIG_SECTIONS``) or its :class:`StageDecl`.
        cfg: the run's effective config; each declared section enters as ``{section: section JSON}``
            (:func:`~rigor.config.base.key_dump`: fields that cannot change an output left out).
        backend: the backend identity the unit runs (kind, weight sha256, ...) or None.
        inputs: content keys of the unit's inputs, in their meaningful order.
        extra: more key parts next to the sections (e.g. a loop job's view ranges); a name may not repeat
            a section.
    Returns:
        64 hex characters (see :func:`rigor.io.store.make_key`).
    """
    decl = StageDecl.of(stage)
    config = {s: key_dump(_section(cfg, s, decl)) for s in decl.sections}
    clash = set(config) & set(extra or {})
    if clash:
        raise RigorError(f"unit key of {name!r}: extra key parts {sorted(clash)} repeat config sections; rename them")
    config.update(extra or {})
    return make_key(name, decl.version, config, backend, inputs)
