"""Words shared by the screen output of every command: counts, dropped-viewpoint reasons, lengths."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

#: What each length of the report is (the report prints these lines under its table).
LENGTHS_GLOSSARY = (
    ("GTSP tour cost", "the solver's tour: straight lines between the viewpoints it chose"),
    ("straight-line", "the route's final tour (after re-solves and drops), straight lines"),
    ("flown", "the mission's path from take-off to landing, detours included"),
)

_IRREGULAR = {"is": "are", "was": "were", "this": "these"}


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 viewpoint"``, ``"2 viewpoints"``, ``"0 viewpoints"`` (``many``: the irregular plural)."""
    if n == 1:
        return f"{n} {word}"
    if many is None:
        many = _IRREGULAR.get(word) or (
            word[:-1] + "ies" if word.endswith("y") and word[-2:-1] not in "aeiou" else word + "s"
        )
    return f"{n} {many}"


_DROP_RULES = (
    (re.compile(r"^outside the flyable box"), "outside the flyable box"),
    (re.compile(r"^inside a keep-out box"), "inside a keep-out box"),
    (re.compile(r"^inside an? (?P<k>.+?) voxel"), "inside an {k} voxel"),
    (
        re.compile(r"^only [\d.]+ m from an? (?P<k>.+?) voxel"),
        "closer than the clearance to an {k} voxel",
    ),
    (re.compile(r"^sealed off"), "sealed off from the take-off"),
    (re.compile(r"^no collision-free leg"), "no collision-free leg found"),
)


def drop_reason(reason: str) -> str:
    """The kind of a dropped viewpoint's reason, without its figures (a key to count by)."""
    head = reason.split(";", 1)[0].strip()
    for rx, key in _DROP_RULES:
        m = rx.match(head)
        if m:
            return key.format(**m.groupdict())
    return re.sub(r"\s*\(.*$", "", head) or "unknown"


def dropped_by_reason(dropped: Iterable[Mapping[str, object]]) -> dict[str, int]:
    """Dropped viewpoints (``summary["dropped"]`` of a route) counted by :func:`drop_reason`,
    the most frequent first."""
    counts: dict[str, int] = {}
    for d in dropped:
        k = drop_reason(str(d.get("reason", "")))
        counts[k] = counts.get(k, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def clusters_removed(dropped: Iterable[Mapping[str, object]]) -> int:
    """How many of the dropped viewpoints took their whole cluster with them (nothing else sees it)."""
    return sum(1 for d in dropped if " removed: " in str(d.get("reason", "")))


def resolves_text(summary: Mapping[str, Any], cap: int | None) -> str:
    """Re-solves as counted against the cap: ``"7 (cap 10) + 5 after dropping viewpoints"``.

    ``--max-resolves`` (of run and route) bounds the lazy edge loop; the re-solve that follows
    each round of dropped viewpoints is not capped, so it is shown apart.
    """
    total = int(summary.get("resolves") or 0)
    hit = ", reached" if summary.get("iteration_cap_hit") else ""
    if "resolves_after_drops" not in summary:  # a route written before the two were counted apart
        if cap is not None and total > cap:
            return f"{total}: at most {cap} in the lazy edge loop (cap {cap}), the rest after dropping viewpoints"
        return f"{total}" + (f" (cap {cap}{hit})" if cap is not None else "")
    after = int(summary.get("resolves_after_drops") or 0)
    text = f"{total - after}" + (f" (cap {cap}{hit})" if cap is not None else "")
    if after:
        text += f" + {after} after dropping viewpoints"
    return text


def dropped_text(n: int, by_reason: dict[str, int], removed: int) -> str:
    """``"3 (sealed off from the take-off 2, ...); 1 inspection cell left without a viewpoint"``."""
    text = str(n)
    if len(by_reason) == 1:
        text += f" ({next(iter(by_reason))})"
    elif by_reason:
        text += " (" + ", ".join(f"{k} {v}" for k, v in by_reason.items()) + ")"
    if removed:
        text += f"; {plural(removed, 'inspection cell')} left without a viewpoint"
    return text
