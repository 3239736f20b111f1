"""The README's Python API example runs and prints what it claims."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_python_api_example_runs(capsys):
    section = README.read_text(encoding="utf-8").split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md (Python API)", "exec"), namespace)
    out = capsys.readouterr().out
    result, value = namespace["result"], namespace["value"]
    # The printed exact value of the final policy is the table's last value.
    assert np.isclose(value, result.table["value"].iloc[-1], rtol=1e-12, atol=0)
    assert list(result.table["iteration"]) == list(range(21)) and "final policy:" in out
