"""The README's Python example runs as written (a user's first contact with the package)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_python_example_runs(capsys):
    (block,) = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("{'SS': 116.5") and printed[1].startswith("MS {'SS->I'")
    assert namespace["curves"].mean("I").shape == (3,)
