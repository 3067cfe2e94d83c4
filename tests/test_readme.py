"""The README's Python examples run as they stand, in order, in a fresh folder (holding only
the datasets of the session's SMOKE_SCALE reproduction, which `rcnav.reproduce` reuses: the
generation of that example is tests/test_reproduce.py's, the same call on the same scale)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def api_examples() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Python API"):]
    section = section[:section.index("\n## ", 1)]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_section_has_examples():
    blocks = api_examples()
    assert len(blocks) >= 4 and all("rcnav." in b for b in blocks)


@pytest.mark.subprocess
@pytest.mark.slow
def test_readme_python_examples_run(tmp_path, smoke_reproduction):
    shutil.copytree(smoke_reproduction[0] / "data", tmp_path / "repro" / "data")
    script = "\n".join(api_examples())
    run = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    lines = run.stdout.splitlines()
    assert lines[0] == "(200, 35) (200,)" and lines[1] == "(4, 100, 35)" and lines[2] == "600 4"
    test_error, paper_error = map(float, lines[3].split())
    assert 0.0 <= test_error < paper_error <= 1.0       # the selected readout beats the paper's rule here
    assert [int(line.split()[0]) for line in lines[4:9]] == [1, 2, 3, 4, 5]
    assert (tmp_path / "repro" / "report.md").stat().st_size > 0
