"""Numba's cache must not outlive a change in a module a kernel inlines.

Numba stamps a cached kernel with its own file only; :func:`compiled.jit` adds a digest
of the imported project modules. The check runs real numba in fresh processes: a kernel
returning a constant from another module is compiled and cached, the other module
changes, and the next process must see the new value.
"""

from __future__ import annotations

import ast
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


def _imports_by_syntax(path: Path) -> set[str]:
    """The project modules a file imports, from its syntax tree (every import statement,
    nested ones too; ``from a import b`` as a and a.b)."""
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names += [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
    return {n for n in names if compiled._module_file(n) is not None}


def test_the_text_scan_finds_every_import_the_syntax_tree_has(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """_imported_modules reads the imports off the text (faster than parsing every
    project file at start-up): on every project file it finds each module the syntax
    tree names, and in a sample of the shapes (several on a line, multi-line, nested,
    under TYPE_CHECKING) exactly those."""
    files = [p for pkg in compiled._PACKAGES for p in (compiled._ROOT / pkg).rglob("*.py")]
    assert len(files) > 80
    for path in files:
        assert _imports_by_syntax(path) <= set(compiled._imported_modules(path)), path
    monkeypatch.setattr(compiled, "_ROOT", tmp_path)
    monkeypatch.setattr(compiled, "_PACKAGES", ("pkg",))
    (tmp_path / "pkg").mkdir()
    for name in ("__init__", "a", "b", "c", "d", "e", "f"):
        (tmp_path / "pkg" / f"{name}.py").write_text("")
    sample = tmp_path / "pkg" / "sample.py"
    sample.write_text(
        textwrap.dedent(
            """
            import pkg.a, pkg.b as b  # two at once
            from pkg import (
                c,  # a comment
                d,
            )
            if TYPE_CHECKING:
                from pkg.e import Name
            def f():
                import pkg.f
            """
        )
    )
    compiled._imported_modules.cache_clear()
    try:
        found = set(compiled._imported_modules(sample))
        assert found == _imports_by_syntax(sample)
        assert found == {"pkg.a", "pkg.b", "pkg", "pkg.c", "pkg.d", "pkg.e", "pkg.f"}
    finally:
        compiled._imported_modules.cache_clear()
