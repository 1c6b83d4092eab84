"""The layering of ../shared/ARCHITECTURE.md, checked over every module of every package.

``toolkit`` imports no sibling; ``ingest`` and ``calib`` import only ``toolkit`` (never
each other, never ``studiocap``); nothing imports ``studiocap``. The check reads the
import statements of every source file (also the ones inside functions, which a test
of ``sys.modules`` after an import would miss), so a lazy import cannot hide a
violation. The toolkit also never imports the distributed engine (Dask): scheduling
is the application's concern.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("toolkit", "ingest", "calib", "studiocap")

#: What each package may import among the project's own packages.
ALLOWED = {
    "toolkit": {"toolkit"},
    "ingest": {"toolkit", "ingest"},
    "calib": {"toolkit", "calib"},
    "studiocap": {"toolkit", "ingest", "calib", "studiocap"},
}
#: Third-party packages a layer must not import.
FORBIDDEN_THIRD_PARTY = {"toolkit": {"dask", "distributed"}}


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """Every module a source file imports: ``(line, absolute dotted name)``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = _module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
    return found


def _sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_every_package_is_scanned():
    files = _sources()
    for pkg in PACKAGES:
        assert any(f.relative_to(ROOT).parts[0] == pkg for f in files), pkg
    assert len(files) > 40


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_module_respects_the_layering(path):
    layer = path.relative_to(ROOT).parts[0]
    bad = []
    for line, name in imported_modules(path):
        top = name.split(".")[0]
        if top in PACKAGES and top not in ALLOWED[layer]:
            bad.append(f"line {line}: {name}")
        if top in FORBIDDEN_THIRD_PARTY.get(layer, ()):
            bad.append(f"line {line}: {name} (not in the {layer} layer)")
    assert not bad, f"{path.relative_to(ROOT)} breaks the layering: " + "; ".join(bad)


def test_the_checker_resolves_relative_imports(tmp_path):
    # a hand-made case: calib/x/y.py doing "from ...ingest import z" names ingest.z
    fake = tmp_path / "calib" / "x"
    fake.mkdir(parents=True)
    f = fake / "y.py"
    f.write_text("from ...ingest import z\nfrom . import w\nimport toolkit.mesh\n")
    assert imported_modules(f, tmp_path) == [(1, "ingest"), (2, "calib.x"), (3, "toolkit.mesh")]
