"""The README's examples run as written (a user's first contact with the package)."""

import json
import re
import shlex
import warnings
from pathlib import Path

import pytest

from msbook.run.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def test_the_python_example_runs_without_warnings(capsys):
    (block,) = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    namespace: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no Python warning either
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("{'SS': 116.5") and printed[1].startswith("I {'SS->I'")
    assert namespace["curves"].mean("I").shape == (3,)
    advice = namespace["advice"]
    assert advice.warnings == () and advice.length >= advice.reliable_length
    series = namespace["series"]
    assert series.output_names == ("width",) and series.outputs.shape == (7980, 1)


def _advise_lines() -> list[list[str]]:
    """The README's `msbook advise` lines on a system (theory only), as argument lists."""
    lines = re.findall(r"^msbook advise +(--setting .*?)(?:#.*)?$", README.read_text(), re.M)
    return [shlex.split(line) for line in lines if "--monte-carlo" not in line]


@pytest.mark.parametrize("argv", _advise_lines(), ids=" ".join)
def test_the_command_line_advice_on_a_system_has_no_warnings(capsys, argv):
    assert main(["advise", *argv]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["warnings"] == [] and report["N"] >= report["reliable_length"]


def test_the_data_example_names_the_shipped_series():
    """The README's --data line reads the example file that the package ships (the file's
    README names its source and licence)."""
    import msbook as ms

    (line,) = re.findall(r"^msbook advise +--data (\S+)", README.read_text(), re.M)
    assert (ROOT / line).resolve() == ms.example_csv().resolve()
    notice = (ms.example_csv().parent / "README.md").read_text()
    assert "Licence" in notice and "NOAA" in notice and "CA535" in notice
