"""``gatsbi segment MAP``: voxel classes free / obstacle / bridge (V_BN) / inspected (V_BI)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gatsbi_cli.cli.common import echo_json, note
from gatsbi_cli.cli.options_map import segment_config, segment_options


@click.command("segment")
@click.argument("map_path", metavar="MAP", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, help="Segmented map (.gmap); may be MAP itself.")
@segment_options()
@click.option("--json", "as_json", is_flag=True, help="Print the class counts as JSON on stdout.")
def cmd(map_path: str, output: str, as_json: bool, **o: Any) -> None:
    """Classify the voxels of MAP (.gmap, or an OctoMap .bt/.ot): a bridge voxel is an occupied
    voxel inside a --box (axis-aligned or yawed) and/or occupied in the bridge grid built by
    'gatsbi map --bridge-topic/--bridge-label-field'. Writes the map with its classes."""
    from gatsbi_cli.errors import UsageError
    from gatsbi_cli.fileio import check_output
    from gatsbi_cli.segment import segment_map
    from gatsbi_cli.sitemap import SiteMap

    cfg = segment_config(o)
    out = Path(output)
    if str(out) == "-" or out.suffix in (".bt", ".ot"):
        raise UsageError(f"-o {output!r}: classes are kept only in a .gmap file; e.g. -o site.gmap")
    check_output(out)  # -o MAP itself is allowed: the map is read whole before the write
    sm = SiteMap.load(map_path)
    seg = segment_map(sm, cfg)
    seg.save(out)
    counts = seg.segment["counts"]
    how = "bridge grid" if seg.segment["bridge_grid"] else "box"
    if seg.segment["bridge_grid"] and cfg.boxes:
        how = "bridge grid + box"
    note(
        f"segment ({how}): {counts['bridge']} bridge (V_BN), {counts['inspected']} inspected (V_BI), "
        f"{counts['obstacle']} obstacle, {counts['free']} free voxels -> {out}"
    )
    if as_json:
        echo_json({"output": str(out), "map": map_path, "res": seg.res, **seg.segment})
