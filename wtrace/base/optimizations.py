"""``Optimizations``: the one switch set every entry point takes.

Every switch changes how much work a query takes, never its answer: images,
hits and coherence counts are bit-identical whatever the set.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Iterable, Union

__all__ = ["Optimizations", "OPTIMIZATIONS", "SWITCHES", "THESIS", "SORT_KEYS", "DEFAULT_SORT_KEY",
           "OptimizationsLike", "check_sort_key"]

OPTIMIZATIONS: tuple[str, ...] = ("pet", "seed", "occ", "set", "packet", "wide")
"""The switches that pay, in canonical order: what "all" turns on."""
#: Every switch of :class:`Optimizations`: the ones that pay, then ``sort``, measured not to
#: (docs/secondary_coherence.md, the renderer's wavefront pass), so "all" leaves it off and
#: "every" turns it on too.
SWITCHES: tuple[str, ...] = OPTIMIZATIONS + ("sort",)
#: The thesis's four switches (the ones a strand of single rays can use).
THESIS: tuple[str, ...] = ("pet", "seed", "occ", "set")
#: Keys the ``sort`` switch can order a bounce's batch by (``render(..., sort_key=...)``).
SORT_KEYS: tuple[str, ...] = ("morton", "direction", "parent")
#: The key that restores the most coherence (docs/secondary_coherence.md).
DEFAULT_SORT_KEY = "direction"

_HELP = "all, every, none, thesis, or a combination such as 'pet,occ' or 'pet+occ' of " + ", ".join(SWITCHES)


def check_sort_key(key) -> str | None:
    """A sort key of :data:`SORT_KEYS`, or None (the wavefront's batches in pixel order)."""
    if key is not None and (not isinstance(key, str) or key not in SORT_KEYS):
        raise ValueError(f"unknown sort_key {key!r}; valid: {', '.join(SORT_KEYS)} or None (pixel order)")
    return key


@dataclass(frozen=True)
class Optimizations:
    """Which optimizations a trace or render uses.

    Attributes
    ----------
    pet : closest-hit early termination: skip boxes whose entry lies beyond the current hit.
    seed : test the previous ray's triangle first (primary rays and each secondary depth).
    occ : occlusion cache: test a shadow ray first against the light's last occluder.
    set : shadow early termination: stop a shadow ray at its first blocker.
    packet : trace primary and shadow rays as screen-tile packets.
    wide : trace single rays (secondary rays, shadow rays outside packets, ``trace()``) through the 8-wide BVH.
    sort : render secondary rays as a batch per bounce (a wavefront pass), sorted by a key
        (``render(..., sort_key=...)``); not in "all", as it does not pay (only in "every").
    """

    pet: bool = False
    seed: bool = False
    occ: bool = False
    set: bool = False
    packet: bool = False
    wide: bool = False
    sort: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            if not isinstance(getattr(self, f.name), bool):
                raise TypeError(f"Optimizations.{f.name} must be a bool, got {getattr(self, f.name)!r}")

    # ----------------------------------------------------------- construction
    @classmethod
    def all(cls) -> "Optimizations":
        """Every switch that pays on (:data:`OPTIMIZATIONS`: all but ``sort``)."""
        return cls(**{name: True for name in OPTIMIZATIONS})

    @classmethod
    def every(cls) -> "Optimizations":
        """Literally every switch on (:data:`SWITCHES`), ``sort`` included."""
        return cls(**{name: True for name in SWITCHES})

    @classmethod
    def none(cls) -> "Optimizations":
        """Every switch off: naive closest-hit for every ray, shadows included."""
        return cls()

    @classmethod
    def parse(cls, value: "OptimizationsLike", name: str = "optimizations") -> "Optimizations":
        """Read "all", "every", "none", "thesis", "pet,occ", "pet+occ", an iterable of names or an ``Optimizations``.

        Raises
        ------
        TypeError
            If ``value`` is none of these kinds (``None`` included).
        ValueError
            On an unknown switch name or an empty list such as ``","``.
        """
        if not isinstance(name, str):
            raise TypeError(f"name must be a str (the argument's name in messages), got {name!r}")
        if isinstance(value, Optimizations):
            return value
        if isinstance(value, str):
            text = value.strip().lower()
            if text == "all":
                return cls.all()
            if text == "every":
                return cls.every()
            if text == "none":
                return cls.none()
            if text == "thesis":
                return cls(**{n: True for n in THESIS})
            names = [p.strip() for p in text.replace("+", ",").split(",")]
            if not text or any(not p for p in names):
                raise ValueError(f"{name} {value!r} has an empty switch name; valid: {_HELP}")
        elif isinstance(value, (list, tuple, set, frozenset)):
            names = []
            for p in value:
                if not isinstance(p, str):
                    raise TypeError(f"{name} entries must be str, got {type(p).__name__}")
                names.append(p.strip().lower())
        else:
            raise TypeError(f"{name} must be a str, a list of switch names or an Optimizations, got {type(value).__name__}")
        unknown = sorted(set(names) - set(SWITCHES))
        if unknown:
            raise ValueError(f"unknown {name} {unknown}; valid: {_HELP}")
        return cls(**{n: True for n in names})

    # ---------------------------------------------------------------- reading
    @property
    def names(self) -> frozenset[str]:
        """The switches that are on."""
        return frozenset(n for n in SWITCHES if getattr(self, n))

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def __str__(self) -> str:
        """Canonical name: "none", "all", "every" or e.g. "pet+occ"."""
        on = self.names
        if not on:
            return "none"
        if on == frozenset(OPTIMIZATIONS):
            return "all"
        if on == frozenset(SWITCHES):
            return "every"
        return "+".join(n for n in SWITCHES if n in on)

    def replace(self, **changes: bool) -> "Optimizations":
        """A copy with some switches changed."""
        current = {n: getattr(self, n) for n in SWITCHES}
        current.update(changes)
        return Optimizations(**current)


#: What entry points accept for ``optimizations``.
OptimizationsLike = Union[str, Iterable[str], Optimizations]
