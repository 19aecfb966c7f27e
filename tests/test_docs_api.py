"""docs/api.md is true: every ```python block runs, in order, in one namespace, from the
repository's top folder (the page's own asserts check what it claims)."""

from __future__ import annotations

import re

from .conftest import REPO

PAGE = REPO / "docs" / "api.md"


def test_every_python_block_of_the_api_page_runs(monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)
    assert len(blocks) >= 4
    monkeypatch.chdir(REPO)
    monkeypatch.delenv("VEHEST_CONFIG", raising=False)
    ns: dict = {}
    for i, block in enumerate(blocks):
        exec(compile(block, f"{PAGE.name} block {i + 1}", "exec"), ns)  # noqa: S102 - the page's own code
    out = capsys.readouterr().out
    assert "total mass" in out and "kg against" in out
