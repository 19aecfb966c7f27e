"""``.ci/check_imports.py`` (run by CI beside the tests) finds cycles and upward imports: on
made-up packages with a known answer, then on vehest itself."""

from __future__ import annotations

import subprocess
import sys

from .conftest import REPO

SCRIPT = REPO / ".ci" / "check_imports.py"


def _pkg(tmp_path, files: dict[str, str]):
    root = tmp_path / "pkg"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def _run(path):
    return subprocess.run([sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True, timeout=60)


def test_a_cycle_hidden_in_a_function_is_found(tmp_path):
    root = _pkg(tmp_path, {"__init__.py": "", "a.py": "from . import b\n",
                           "b.py": "def f():\n    from .c import g\n", "c.py": "from .a import x\n",
                           "d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import a\n"})
    r = _run(root)
    assert r.returncode == 1
    assert "import cycle (3 modules): pkg.a -> pkg.b -> pkg.c" in r.stdout
    assert "pkg.d" not in r.stdout  # TYPE_CHECKING imports are not dependencies


def test_a_cycle_between_packages_is_found(tmp_path):
    root = _pkg(tmp_path, {"__init__.py": "", "x/__init__.py": "", "x/one.py": "from ..y.two import f\n",
                           "y/__init__.py": "", "y/two.py": "def f(): pass\n", "y/three.py": "from ..x import one\n"})
    r = _run(root)
    assert r.returncode == 1 and "x (package) -> y (package)" in r.stdout


def test_no_cycles_passes(tmp_path):
    root = _pkg(tmp_path, {"__init__.py": "", "a.py": "from . import b\n", "b.py": "import os\n"})
    r = _run(root)
    assert r.returncode == 0 and "0 cycles" in r.stdout


def test_vehest_has_no_cycles_and_no_upward_imports():
    r = _run(REPO / "vehest_cli")
    assert r.returncode == 0, r.stdout
