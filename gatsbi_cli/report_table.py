"""The inspection report as a terminal table: what ``gatsbi report`` and ``gatsbi run`` print.

:func:`report_table` renders a :func:`gatsbi_cli.report.build_report` body as aligned label /
value rows; :func:`coverage_rows` gives the rows of its surface coverage section.
"""

from __future__ import annotations

from typing import Any

from gatsbi_cli.wording import LENGTHS_GLOSSARY, dropped_text, plural, resolves_text


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) < 1e5 else f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) or "none"
    if isinstance(v, list):
        return ":".join(_fmt(x) for x in v)
    return str(v)


def report_table(doc: dict[str, Any]) -> str:
    """The report as an aligned two-column text table (what ``gatsbi report`` prints).

    Parameters
    ----------
    doc : dict
        A :func:`gatsbi_cli.report.build_report` body.

    Returns
    -------
    str
        One row per figure, then the glossary of lengths when a tour or route is in ``doc``.
    """
    rows: list[tuple[str, object]] = []
    m, p, r, f, t = (doc.get(k, {}) for k in ("map", "plan", "route", "flight", "tour"))
    if m:
        rows += [
            (
                "map voxels (known / occupied)",
                f"{m['known_voxels']} / {m['occupied_voxels']} at {m['res_m']:g} m",
            ),
            ("bridge voxels (map)", m["bridge_voxels"]),
        ]
        if m.get("inspected_voxels"):
            rows.append(("already inspected voxels", m["inspected_voxels"]))
    if p:
        cover = p.get("model") == "cover"
        rows += [
            (
                "exposed bridge faces" if cover else "inspection cells",
                f"{_fmt(p['inspection_voxels'])}"
                + (
                    f" ({_fmt(p.get('camera'))} camera)"
                    if cover
                    else f" at {_fmt(p['inspect_res_m'])} m"
                ),
            ),
            ("  inspectable", p["inspectable"]),
            (
                "  uninspectable",
                f"{_fmt(p['uninspectable'])} ({_fmt(p['uninspectable_by_reason'])})",
            ),
            (
                ("photos planned (+ alternatives)", f"{p['photos']} (+ {p['alternatives']})")
                if cover and p.get("photos") is not None
                else ("photos planned" if cover else "viewpoints (candidates)", p["viewpoints"])
            ),
            (
                (
                    "view distance / max incidence",
                    f"{_fmt(p['view_m'])} m / {_fmt(p.get('max_incidence_deg'))} deg",
                )
                if cover
                else ("view distance / cone", f"{_fmt(p['view_m'])} m / {_fmt(p['cone_deg'])} deg")
            ),
        ]
    if t:
        rows.append(
            (
                "GTSP tour cost",
                f"{_fmt(t.get('length_m'))} m ({_fmt(t.get('mode'))}, {_fmt(t.get('time_s'))} s)",
            )
        )
    if r:
        rows += [
            ("photos", r["photos"]),
            *(
                [
                    (
                        "cells photographed (plan bookkeeping)",
                        f"{_fmt(r.get('photographed_inspection_voxels'))} ({_fmt(100 * r['photographed_fraction']) if r.get('photographed_fraction') is not None else '-'} %)",
                    )
                ]
                if r.get("photographed_inspection_voxels") is not None
                else []
            ),
            (
                "straight-line / flown length",
                f"{_fmt(r['tour_length_m'])} / {_fmt(r['flown_length_m'])} m",
            ),
            (
                "legs planned / replanned",
                f"{_fmt(r['legs_planned'])} / {_fmt(r['legs_replanned'])}",
            ),
            ("re-solves", resolves_text(r, r.get("max_resolves"))),
            (
                "dropped viewpoints",
                dropped_text(
                    int(r.get("dropped") or 0),
                    r.get("dropped_by_reason") or {},
                    int(r.get("clusters_removed") or 0),
                ),
            ),
        ]
    if f:
        rows.append(
            (
                "estimated flight time",
                f"{f['estimated_time_s'] / 60:.1f} min at {f['speed_m_s']:g} m/s, stopping {f['hold_s']:g} s per photo",
            )
        )
    rows += coverage_rows(doc.get("coverage"))
    mi = doc.get("mission")
    if mi:
        rows.append(("mission", f"{mi.get('file')} ({plural(int(mi.get('items') or 0), 'item')})"))
    st = doc.get("stages_s")
    if st:
        rows.append(("time per stage", ", ".join(f"{k} {v:.1f}s" for k, v in st.items())))
        rows.append(("total time", f"{doc['total_s']:.1f} s"))
    width = max((len(k) for k, _ in rows), default=10)
    lines = [f"{k.ljust(width)}  {_fmt(v)}" for k, v in rows]
    if t or r:
        lines += ["lengths:"] + [f"  {k.ljust(width - 2)}  {v}" for k, v in LENGTHS_GLOSSARY]
    return "\n".join(lines)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * float(v):.1f} %"


def coverage_rows(cov: dict[str, Any] | None) -> list[tuple[str, object]]:
    """Table rows of the surface coverage read back from the mission file (map, true mesh).

    Parameters
    ----------
    cov : dict, optional
        The ``coverage`` section of a report.

    Returns
    -------
    list of (str, object)
        Label and value per row; none without ``cov``.
    """
    rows: list[tuple[str, object]] = []
    if not cov:
        return rows
    for key, label in (
        ("map", "surface coverage (map)"),
        ("truth", "surface coverage (true mesh)"),  # spots >= 1 m off the mesh
    ):
        c = cov.get(key)
        if not isinstance(c, dict) or "fraction" not in c:
            continue
        ins = sum((c.get("area_m2", {}).get("inspectable") or {}).values())
        by = c.get("by_class") or {}
        rows.append(
            (
                label,
                f"{_pct(c['fraction'])} of {ins:.0f} m2 inspectable (top {_pct(by.get('top'))}, "
                f"sides {_pct(by.get('side'))}, underside {_pct(by.get('underside'))}); "
                f"{_pct(c.get('fraction_of_all_surface'))} of all bridge surface",
            )
        )
        a = c.get("any_spot")
        if isinstance(a, dict) and "fraction" in a:
            ab = a.get("by_class") or {}
            rows.append(
                (
                    "  spots < 1 m off the mesh too",
                    f"{_pct(a.get('fraction'))} of {sum((a.get('inspectable_m2') or {}).values()):.0f}"
                    f" m2 (top {_pct(ab.get('top'))}, sides {_pct(ab.get('side'))}, underside "
                    f"{_pct(ab.get('underside'))})",
                )
            )
        if c.get("min_clearance_m") is not None:
            rows.append(
                (
                    "min leg clearance to truth",
                    f"{_fmt(c['min_clearance_m'])} m ({c.get('legs_under_1m')} legs under 1 m)",
                )
            )
    return rows
