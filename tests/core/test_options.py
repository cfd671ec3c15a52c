"""One definition per stage option: the stage commands and ``gatsbi run`` agree on names,
defaults and exit statuses; the safety default is 1 m + the map resolution everywhere."""

from __future__ import annotations

import click
import pytest

from gatsbi_cli.clearance import below_default_warning, default_clearance, surface_bound
from gatsbi_cli.cli.main import cli
from gatsbi_cli.cli.options import RUN_DEFAULTS, parse_yawed_box
from gatsbi_cli.errors import UsageError
from tests.conftest import run_cli


def _params(name: str) -> dict[str, click.Parameter]:
    cmd = cli.get_command(click.Context(cli), name)
    assert cmd is not None
    return {p.name: p for p in cmd.params if p.name}


@pytest.mark.parametrize("stage", ["map", "segment", "plan", "route"])
def test_run_shares_every_stage_option(stage: str) -> None:
    run = _params("run")
    only_stage = {"output", "as_json", "start", "end", "map_path", "log", "tour", "instance"}
    only_stage |= {"solve_mode"}  # route's re-solve mode is run's --mode
    for name, p in _params(stage).items():
        if name in only_stage or not isinstance(p, click.Option):
            continue
        assert name in run, f"gatsbi run lacks {stage}'s --{name.replace('_', '-')}"
        q = run[name]
        assert isinstance(q, click.Option)
        assert q.opts == p.opts, name
        if name in RUN_DEFAULTS:
            assert q.default == RUN_DEFAULTS[name][0] and RUN_DEFAULTS[name][1] in (q.help or "")
        else:
            assert q.default == p.default, name
            if name != "seed":  # same range and default; each command says what it seeds
                assert q.help == p.help, name


def test_clearance_rule() -> None:
    assert default_clearance(0.5) == 1.5 and default_clearance(0.2) == pytest.approx(1.2)
    assert surface_bound(1.52, 0.5) == pytest.approx(1.02) and surface_bound(0.3, 0.5) == 0.0
    assert below_default_warning(1.5, 0.5) is None
    w = below_default_warning(0.5, 0.5)
    assert w is not None and "below the safe default 1.5 m" in w and "0.00 m" in w


def test_help_states_the_default_and_its_reason() -> None:
    for name in ("plan", "route", "run"):
        code, out, _ = run_cli([name, "--help"])
        flat = " ".join(out.split())
        assert code == 0 and "1 m + the map resolution" in flat, name


def test_same_mistake_same_exit_status(tmp_path) -> None:
    for args in (["map", "x.mcap", "--res", "0"], ["run", "x.mcap", "--res", "0", "-o", "o"]):
        code, _, err = run_cli(args)
        assert code == 2 and err.startswith("error:") and "--res" in err, (args, err)
    assert not (tmp_path / "o").exists()


def test_box_yaw_forms_agree() -> None:
    assert parse_yawed_box("0,0,0:10,4,3@30", "--box") == ((0, 0, 0), (10, 4, 3), 30.0)
    assert parse_yawed_box("0,0,0:10,4,3:30", "--box") == ((0, 0, 0), (10, 4, 3), 30.0)
    assert parse_yawed_box("0,0,0:10,4,3", "--box")[2] is None
    with pytest.raises(UsageError, match="yaw"):
        parse_yawed_box("0,0,0:10,4,3@abc", "--box")


def test_route_default_clearance_without_a_plan_value() -> None:
    from gatsbi_cli.motion import RouteConfig, route_tour
    from tests.motion.scenes import box_map, make_plan

    sm = box_map(walls=[])
    plan = make_plan([(3.0, 3.0, 3.0), (8.0, 5.0, 4.0)], [0, 1], clearance=None)
    route = route_tour(sm, plan, [0, 1], RouteConfig())
    assert route.params["clearance"] == pytest.approx(1.0 + sm.res)
    s = route.summary
    assert s["min_clearance_m"] >= 1.0 + sm.res - 1e-9
    assert s["min_surface_clearance_bound_m"] == pytest.approx(
        s["min_clearance_m"] - sm.res, abs=1e-3
    )


@pytest.mark.parametrize(
    ("cmd", "name", "metavar", "folder"),
    [
        ("run", "previous", "OUTDIR", True),
        ("run", "into", "MAP", False),
        ("map", "into", "MAP", False),
        ("run", "flown_mission", "MISSION", False),
        ("map", "flown_mission", "MISSION", False),
    ],
)
def test_flight_path_options(cmd: str, name: str, metavar: str, folder: bool) -> None:
    p = _params(cmd)[name]
    assert isinstance(p, click.Option) and isinstance(p.type, click.Path)
    assert p.default is None and p.metavar == metavar and p.help
    assert (p.type.file_okay, p.type.dir_okay) == ((False, True) if folder else (True, False))


def test_flight_path_option_refuses_the_wrong_kind(tmp_path) -> None:
    log = tmp_path / "x.mcap"
    log.write_bytes(b"")
    code, _, err = run_cli(["map", str(log), "--into", str(tmp_path)])
    assert code == 2 and "--into" in err and "directory" in err, err
    code, _, err = run_cli(["run", str(log), "--previous", str(log), "-o", str(tmp_path / "o")])
    assert code == 2 and "--previous" in err and "file" in err, err
