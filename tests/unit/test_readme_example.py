"""The README's library example runs as printed (in a temporary folder: it writes field.vti)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pyvista as pv

README = Path(__file__).resolve().parents[2] / "README.md"


def library_example() -> str:
    match = re.search(r"<!-- library-example -->\s*```python\n(.*?)```", README.read_text(), re.S)
    assert match, "README.md has no ```python block after <!-- library-example -->"
    return match.group(1)


def test_readme_library_example_runs(tmp_path, capsys):
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(library_example(), "README.md:library-example", "exec"), {"__name__": "readme_example"})
    finally:
        os.chdir(here)
    image = pv.read(tmp_path / "field.vti")
    assert "displacement" in image.point_data and image.n_points > 0
    assert "det_S" in capsys.readouterr().out
