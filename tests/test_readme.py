"""The README's Python snippets run as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README shows a script that composes toolkit functions"
    for code in blocks:
        exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert out.strip()


def test_readme_names_the_two_commands():
    text = README.read_text()
    assert "bash scripts/setup.sh && .venv/bin/studiocap demo --out demo-out" in text
    assert "bash scripts/setup.sh && .venv/bin/python -m pytest" in text
