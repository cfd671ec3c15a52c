"""One JSON ``default=`` for every document gatsbi prints or writes (fileio.json_default)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gatsbi_cli.cli import common
from gatsbi_cli.fileio import json_default
from gatsbi_cli.sim import online_output


def test_numpy_values_become_python_values() -> None:
    doc = {
        "i": np.int64(7),
        "u": np.uint8(255),
        "f": np.float32(0.5),
        "a": np.arange(6, dtype=np.int32).reshape(2, 3),
        "s": np.array(2.25),
    }
    back = json.loads(json.dumps(doc, default=json_default))
    assert back == {"i": 7, "u": 255, "f": 0.5, "a": [[0, 1, 2], [3, 4, 5]], "s": 2.25}
    assert type(back["i"]) is int and type(back["f"]) is float


@pytest.mark.parametrize("value", [object(), Path("x.gmap"), {1, 2}, b"raw"])
def test_unknown_types_raise_instead_of_becoming_strings(value: object) -> None:
    with pytest.raises(TypeError, match="not JSON serialisable"):
        json.dumps({"v": value}, default=json_default)


def test_echo_json_and_the_simulate_report_share_it(capsys: pytest.CaptureFixture[str]) -> None:
    common.echo_json({"n": np.int16(3), "xyz": np.zeros(3)})
    assert json.loads(capsys.readouterr().out) == {"n": 3, "xyz": [0.0, 0.0, 0.0]}
    with pytest.raises(TypeError):
        common.echo_json({"p": Path("a")})
    # neither module keeps a copy of its own (the simulate report once turned unknowns into str)
    assert not hasattr(common, "_json_default")
    assert not hasattr(online_output, "_json_default")
    assert "json_default" in Path(online_output.__file__).read_text()
