"""``gatsbi info LOG``: what is in a recorded log (topics, types, counts, frames, span)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from gatsbi_cli.cli.common import echo_json

if TYPE_CHECKING:
    from gatsbi_cli.logs.describe import DescriptionJson
    from gatsbi_cli.logs.poses import TfEdge


@click.command("info")
@click.argument("log", nargs=-1, required=True, type=click.Path(exists=False, dir_okay=True))
@click.option("--json", "as_json", is_flag=True, help="Print the description as one JSON document.")
def cmd(log: tuple[str, ...], as_json: bool) -> None:
    """Describe LOG: format, span, topics (type, count, rate, frame ids), the cloud, pose and
    NavSatFix topics gatsbi would pick, the TF tree and the point fields of each cloud topic.

    LOG is a ROS1 .bag, a ROS2 bag directory, a .db3 or .mcap file; several .bag files (or a
    directory of them) are read as one split recording.
    """
    from gatsbi_cli.logs import open_log

    with open_log(list(log)) as src:
        doc = src.describe()
    if as_json:
        echo_json(doc)
    else:
        click.echo(render(doc))


def render(doc: DescriptionJson) -> str:
    """The text form of :meth:`LogSource.describe`."""
    path = doc["path"] if isinstance(doc["path"], str) else ", ".join(doc["path"])
    lines = [
        f"log:      {path}",
        f"format:   {doc['format']}",
        (
            f"span:     {doc['start']} .. {doc['end']} ({doc['duration_s']:.3f} s, {doc['messages']} messages)"
            if doc["messages"]
            else "span:     no messages"
        ),
        "topics:",
    ]
    w = max([len(t["name"]) for t in doc["topics"]] + [5])
    wt = max([len(t["type"]) for t in doc["topics"]] + [4])
    for t in doc["topics"]:
        rate = f"{t['rate_hz']:8.2f} Hz" if t["rate_hz"] is not None else " " * 11
        frames = ",".join(t["frame_ids"])
        extra = f" -> {t['child_frame_id']}" if t.get("child_frame_id") else ""
        flag = "" if t["decodable"] else "  [no definition]"
        lines.append(
            f"  {t['name']:<{w}}  {t['type']:<{wt}}  {t['count']:>7}  {rate}  {frames}{extra}{flag}"
        )
    lines.append("picks:")
    for key, option in (("cloud", "--cloud-topic"), ("pose", "--pose-topic"), ("geo", "NavSatFix")):
        c = doc["choice"][key]
        if c.get("topic"):
            lines.append(f"  {key:<5} {c['topic']}")
        elif c.get("error"):
            lines.append(f"  {key:<5} none: {c['error']}")
        else:
            lines.append(f"  {key:<5} none ({option}: no candidate)")
    tf = doc["tf"]
    if tf["edges"]:
        lines.append(f"tf tree ({len(tf['frames'])} frames):")
        if tf.get("note"):
            lines.append(f"  ({tf['note']})")
        children: dict[str, list[TfEdge]] = {}
        for e in tf["edges"]:
            children.setdefault(e["parent"], []).append(e)

        def walk(frame: str, depth: int) -> None:
            for e in children.get(frame, []):
                n = e["count"] if tf.get("complete", True) else f">= {e['count']}"
                kind = "static" if e["static"] else f"{n} transforms"
                lines.append(f"  {'  ' * depth}{e['child']}  ({kind})")
                walk(e["child"], depth + 1)

        for root in tf["roots"]:
            lines.append(f"  {root}")
            walk(root, 1)
    else:
        lines.append("tf tree:  none")
    for t in doc["topics"]:
        cloud = t.get("cloud")
        if not cloud:
            continue
        ptime = f", per-point time {cloud['point_time']!r}" if cloud.get("point_time") else ""
        lines.append(
            f"fields of {t['name']} ({cloud['height']}x{cloud['width']} points, point_step "
            f"{cloud['point_step']}, {'big' if cloud['is_bigendian'] else 'little'}-endian{ptime}):"
        )
        lines.append(
            "  "
            + ", ".join(
                f"{f['name']}:{f['datatype']}@{f['offset']}"
                + (f"x{f['count']}" if f["count"] != 1 else "")
                for f in cloud["fields"]
            )
        )
    for w_ in doc["warnings"]:
        lines.append(f"warning:  {w_}")
    return "\n".join(lines)
