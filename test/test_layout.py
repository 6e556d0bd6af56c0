"""The layout of docs/design.md ("Layers"): studies import core and io, never commands or ros,
and none of core, io or studies pulls in rclpy."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "loadcarriage_ros"


def _imported(path: Path) -> set[str]:
    """Absolute module names imported by a file of the package (relative imports resolved)."""
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1] + ["__init__"]
    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.ImportFrom):
            if n.level:
                base = parts[:len(parts) - n.level]
                out.add(".".join(base + ([n.module] if n.module else [])))
                if not n.module:
                    out |= {".".join(base + [a.name]) for a in n.names}
            elif n.module:
                out.add(n.module)
        elif isinstance(n, ast.Import):
            out |= {a.name for a in n.names}
    return out


def test_studies_import_neither_commands_nor_ros():
    bad = []
    for f in sorted((PKG / "studies").rglob("*.py")):
        for m in _imported(f):
            if m.startswith(("loadcarriage_ros.commands", "loadcarriage_ros.ros", "rclpy")):
                bad.append((str(f.relative_to(PKG)), m))
    assert not bad, bad


def test_io_and_core_do_not_import_studies_or_commands():
    bad = []
    for sub in ("core", "io"):
        for f in sorted((PKG / sub).rglob("*.py")):
            for m in _imported(f):
                if m.startswith(("loadcarriage_ros.studies", "loadcarriage_ros.commands")):
                    bad.append((str(f.relative_to(PKG)), m))
    assert not bad, bad


def test_importing_every_study_loads_no_rclpy():
    mods = sorted(".".join(f.relative_to(PKG.parent).with_suffix("").parts).removesuffix(".__init__")
                  for f in (PKG / "studies").rglob("*.py"))
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=PKG.parent, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
