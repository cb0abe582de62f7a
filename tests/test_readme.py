"""The README's examples run as written (the cohort line aside: it needs a user's manifest)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def using_it_blocks() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Using it"):text.index("\n## ", text.index("## Using it") + 1)]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_using_it_examples_run(tmp_path, monkeypatch, capsys):
    blocks = using_it_blocks()
    assert len(blocks) == 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks[0], "README: model", "exec"), namespace)
    assert namespace["state"].jacobian.shape == (638, 48)
    cohort = [line for line in blocks[1].splitlines() if line.startswith("batch = run_batch(")]
    assert len(cohort) == 1
    exec(compile(blocks[1].replace(cohort[0], ""), "README: trials", "exec"), namespace)
    assert (tmp_path / "flex45.nc").exists()
    assert "C5-C6" in capsys.readouterr().out
