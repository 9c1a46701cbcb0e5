"""Numba's cache must not outlive a change in a module a kernel inlines.

Numba stamps a cached kernel with its own file only; :func:`compiled.jit` adds a digest
of the imported project modules. The check runs real numba in fresh processes: a kernel
returning a constant from another module is compiled and cached, the other module
changes, and the next process must see the new value.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import compiled

pytestmark = pytest.mark.skipif(not compiled.ENABLED, reason="numba switched off")

_RUN = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import compiled
    compiled._ROOT = Path(sys.argv[1])
    compiled._PACKAGES = ("pkg",)
    import pkg.kernel
    print(pkg.kernel.value())
    """
)


def _write_package(root: Path, constant: int) -> None:
    pkg = root / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "constants.py").write_text(f"VALUE = {constant}\n")
    (pkg / "kernel.py").write_text(
        "from compiled import jit\nfrom pkg.constants import VALUE\n\n\n"
        "@jit\ndef value() -> int:\n    return VALUE\n"
    )


def _value(root: Path) -> int:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *sys.path])}
    out = subprocess.run(
        [sys.executable, "-c", _RUN, str(root)], env=env, capture_output=True, text=True, check=True
    )
    return int(out.stdout.split()[-1])


def test_a_changed_imported_constant_recompiles_the_kernel(tmp_path: Path) -> None:
    _write_package(tmp_path, 1)
    assert _value(tmp_path) == 1
    assert list((tmp_path / "pkg" / "__pycache__").glob("kernel.*.nbi")), "kernel not cached"
    assert _value(tmp_path) == 1  # from the cache
    (tmp_path / "pkg" / "constants.py").write_text("VALUE = 2\n")
    assert _value(tmp_path) == 2


def test_the_digest_follows_imports_transitively(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(compiled, "_ROOT", tmp_path)
    monkeypatch.setattr(compiled, "_PACKAGES", ("pkg",))
    _write_package(tmp_path, 1)
    (tmp_path / "pkg" / "top.py").write_text("from pkg import kernel\n")
    top = tmp_path / "pkg" / "top.py"
    before = compiled.source_digest.__wrapped__(top)
    (tmp_path / "pkg" / "constants.py").write_text("VALUE = 3\n")
    compiled._imported_modules.cache_clear()
    assert compiled.source_digest.__wrapped__(top) != before
