"""A patient's plan (which exercises, how often, from when to when) and adherence to it.

A plan is a YAML file, for one exercise or several::

    patient: anna                  # optional: refused for another patient
    exercises:
      - exercise: shoulder_abduction   # a catalogue name
        times_per_week: 3              # or  frequency: daily  (the default: daily)
        start: 2026-01-05              # default: the day the plan is stored
        end: 2026-03-01                # optional, the last day (inclusive)
        sets: 2
        repetitions: 10
        target: 150                    # in the exercise's unit (deg; the sit-to-stand: cm)
        unit: deg                      # optional; must be the exercise's
      - exercise: sit_to_stand
        frequency: daily

Keys other than ``patient`` and ``exercises`` at the top are defaults for every exercise. A
mapping with ``exercise`` at the top is a one-exercise plan, so a prescription file
(``conf/exercise_prescriptions/*.yaml``, :mod:`eetorch.exercise.prescription`) is one: its
``target_angle`` is the target, its ``tempo``, ``tempo_tolerance``, ``rest`` and ``side`` are
kept as details; a list of exercises is a plan too.

Adherence (:func:`adherence`), per ISO week (Monday to Sunday): an exercise is *due*
``times_per_week`` times (``daily``: 7), clipped to the days of the week within its ``start``
and ``end`` (a plan from a Thursday is due at most 4 times that week); it is *done* on each day
(the session's local date) with a session of it of at least one repetition, a day counted once
and no more often than due. A week over with sessions due and none done is *missed*.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from datetime import date, timedelta
from pathlib import Path
from typing import Any

from eetorch.errors import InputError

__all__ = ["ITEM_FIELDS", "adherence", "iso_week", "load_plan", "normalise_plan"]

ITEM_FIELDS = (
    "exercise",
    "times_per_week",
    "frequency",
    "start",
    "end",
    "sets",
    "repetitions",
    "target",
    "unit",
    "tolerance",
)
"""The fields of one exercise of a plan."""

_DETAILS = ("tempo", "tempo_tolerance", "rest", "side")
"""A prescription file's fields that a plan keeps as details."""


def load_plan(path: str | Path) -> dict[str, Any]:
    """Read a plan file (or a prescription file) and check it.

    Returns:
        ``{"patient": name or None, "exercises": [...], "source": path}``, the exercises as
        :func:`normalise_plan` gives them (``start`` defaulting to today).

    Raises:
        InputError: no such file, not YAML, or a plan that is not valid (naming the file and
            the field).
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such plan file")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise InputError(f"{path}: not a YAML file ({first})") from None
    patient = data.get("patient") if isinstance(data, Mapping) else None
    return {
        "patient": None if patient is None else str(patient),
        "exercises": normalise_plan(data, where=str(path)),
        "source": str(path),
    }


def _date(v: Any, where: str) -> date:
    if isinstance(v, date):
        return v
    try:
        return date.fromisoformat(str(v))
    except ValueError:
        raise InputError(f"{where}: {v!r} is not a date (YYYY-MM-DD)") from None


def _whole(v: Any, where: str, lo: int, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        span = f"{lo}..{hi}" if hi is not None else f">= {lo}"
        raise InputError(f"{where}: must be a whole number {span}, got {v!r}")
    return v


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{where}: must be a number, got {v!r}")
    return float(v)


def _item(d: Any, where: str, today: date) -> dict[str, Any]:
    from eetorch.catalogue import CATALOGUE

    if not isinstance(d, Mapping):
        raise InputError(f"{where}: an exercise of a plan must be a mapping, got {d!r}")
    known = set(ITEM_FIELDS) | set(_DETAILS) | {"target_angle", "details"}
    unknown = sorted(set(map(str, d)) - known)
    if unknown:
        raise InputError(f"{where}: unknown fields {unknown}; known: {sorted(known)}")
    ex = d.get("exercise")
    if ex not in CATALOGUE:
        raise InputError(
            f"{where}: exercise: {ex!r} is not a catalogue exercise; known: "
            f"{', '.join(sorted(CATALOGUE))}"
        )
    if "times_per_week" in d and "frequency" in d:
        raise InputError(f"{where}: give times_per_week or frequency, not both")
    if "frequency" in d:
        if d["frequency"] != "daily":
            raise InputError(f"{where}: frequency: only 'daily', got {d['frequency']!r}")
        times = 7
    else:
        times = _whole(d.get("times_per_week", 7), f"{where}: times_per_week", 1, 7)
    start = _date(d["start"], f"{where}: start") if d.get("start") is not None else today
    end = _date(d["end"], f"{where}: end") if d.get("end") is not None else None
    if end is not None and end < start:
        raise InputError(f"{where}: end {end} is before start {start}")
    if d.get("details") is not None and not isinstance(d["details"], Mapping):
        raise InputError(f"{where}: details must be a mapping, got {d['details']!r}")
    if "target" in d and "target_angle" in d:
        raise InputError(f"{where}: give target or target_angle, not both")
    target = d.get("target", d.get("target_angle"))
    unit = d.get("unit", CATALOGUE[ex].unit)
    if unit != CATALOGUE[ex].unit:
        raise InputError(f"{where}: unit: {ex} is measured in {CATALOGUE[ex].unit}, not {unit!r}")
    opt = lambda k, f: None if d.get(k) is None else f(d[k], f"{where}: {k}")  # noqa: E731
    return {
        "exercise": ex,
        "times_per_week": times,
        "start": start.isoformat(),
        "end": None if end is None else end.isoformat(),
        "sets": opt("sets", lambda v, w: _whole(v, w, 1)),
        "repetitions": opt("repetitions", lambda v, w: _whole(v, w, 1)),
        "target": None if target is None else _number(target, f"{where}: target"),
        "unit": unit,
        "tolerance": opt("tolerance", _number),
        "details": {
            **(d.get("details") or {}),
            **{k: d[k] for k in _DETAILS if d.get(k) is not None},
        },
    }


def normalise_plan(
    plan: Mapping[str, Any] | list, *, where: str = "plan", today: date | None = None
) -> list[dict[str, Any]]:
    """A plan's exercises, checked: each ``{"exercise", "times_per_week" (1..7), "start"
    (ISO date), "end" (ISO date or None), "sets", "repetitions", "target", "unit",
    "tolerance", "details"}``.

    Args:
        plan: a mapping with ``exercises`` (its other keys but ``patient`` and ``source``
            defaults for each), a mapping with ``exercise`` (one exercise), or a list.
        where: the plan's name for messages (its file).
        today: the default start (default: today).

    Raises:
        InputError: not a plan, a field that is not valid, or two periods of one exercise that
            overlap.
    """
    today = today or date.today()
    if isinstance(plan, Mapping) and "exercises" in plan:
        defaults = {k: v for k, v in plan.items() if k not in ("exercises", "patient", "source")}
        raw = plan["exercises"]
        if not isinstance(raw, list) or not raw:
            raise InputError(f"{where}: exercises must be a non-empty list")
        entries = [({**defaults, **e} if isinstance(e, Mapping) else e) for e in raw]
        names = [f"{where}: exercises[{k}]" for k in range(len(raw))]
    elif isinstance(plan, Mapping) and "exercise" in plan:
        entries = [{k: v for k, v in plan.items() if k not in ("patient", "source")}]
        names = [where]
    elif isinstance(plan, list) and plan:
        entries, names = plan, [f"{where}: [{k}]" for k in range(len(plan))]
    else:
        raise InputError(
            f"{where}: not a plan (a mapping with exercises, or with an exercise, or a list)"
        )
    items = [_item(e, n, today) for e, n in zip(entries, names)]
    for i, a in enumerate(items):
        for b in items[i + 1 :]:
            if a["exercise"] == b["exercise"] and _overlap(a, b):
                raise InputError(
                    f"{where}: {a['exercise']} is planned twice for the same days "
                    f"({a['start']}..{a['end'] or ''} and {b['start']}..{b['end'] or ''})"
                )
    return items


def _overlap(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    far = date.max.isoformat()
    return a["start"] <= (b["end"] or far) and b["start"] <= (a["end"] or far)


def iso_week(d: date) -> str:
    """The ISO week of ``d``: ``YYYY-Www``."""
    y, w, _ = d.isocalendar()
    return f"{y}-W{w:02d}"


def _week_row(
    monday: date, items: list[Mapping[str, Any]], days: set[tuple[str, date]], today: date
) -> dict[str, Any]:
    sunday = monday + timedelta(days=6)
    per: dict[str, dict[str, int]] = {}
    for it in items:
        lo = max(monday, date.fromisoformat(it["start"]))
        hi = min(sunday, date.fromisoformat(it["end"])) if it["end"] else sunday
        e = per.setdefault(it["exercise"], {"due": 0, "done": 0})
        if hi < lo:
            continue
        n_days = (hi - lo).days + 1
        due = n_days if it["times_per_week"] >= 7 else min(int(it["times_per_week"]), n_days)
        last = min(hi, today)
        done = sum(1 for ex, d in days if ex == it["exercise"] and lo <= d <= last)
        e["due"] += due
        e["done"] += min(done, due)
    due = sum(e["due"] for e in per.values())
    done = sum(e["done"] for e in per.values())
    over = sunday < today
    return {
        "week": iso_week(monday),
        "start": monday.isoformat(),
        "due": due,
        "done": done,
        "fraction": done / due if due else None,
        "over": over,
        "missed": over and due > 0 and done == 0,
        "exercises": per,
    }


def adherence(
    items: list[Mapping[str, Any]],
    days: Iterable[tuple[str, date]],
    *,
    week: date | None = None,
    today: date,
) -> dict[str, Any]:
    """The sessions done against a plan, per ISO week (see the module docstring).

    Args:
        items: the plan's exercises (:func:`normalise_plan`; ``start``/``end`` ISO dates).
        days: ``(exercise, local date)`` of each session with at least one repetition
            (repeats are counted once).
        week: a day of the week to report (default: ``today``'s).
        today: the last day whose sessions count.

    Returns:
        The week's ``{"week": "YYYY-Www", "start": its Monday, "due", "done", "fraction"
        (done / due, ``None`` where nothing is due), "over", "missed", "exercises": {name:
        {"due", "done"}}}`` with ``"weeks"``: those rows for every week from the plan's first
        start to ``today``'s week (``[]`` before the plan starts).
    """
    day_set = set(days)
    week = week or today
    first = min(date.fromisoformat(it["start"]) for it in items)
    monday = first - timedelta(days=first.weekday())
    weeks = []
    while monday <= today:
        weeks.append(_week_row(monday, items, day_set, today))
        monday += timedelta(days=7)
    out = _week_row(week - timedelta(days=week.weekday()), items, day_set, today)
    out["weeks"] = weeks
    return out
