"""Provenance of a cohort study's rows: file hashes, the code version, the input hash that
decides whether a trial is recomputed."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Mapping

from ...core.errors import DataError
from ...io.trial import file_sha256
from .manifest import Manifest, TrialSpec

REPO = Path(__file__).resolve().parents[3]


def path_sha256(path) -> str:
    """Hex sha256 of a file's bytes (io.trial.file_sha256) or of a bag folder: its files'
    relative names and hashes, in name order."""
    p = Path(path)
    if not p.is_dir():
        return file_sha256(p)
    h = hashlib.sha256()
    for f in sorted(x for x in p.rglob("*") if x.is_file()):
        h.update(f.relative_to(p).as_posix().encode())
        h.update(file_sha256(f).encode())
    return h.hexdigest()


def code_version() -> tuple[str, str]:
    """(package version [+ dirty marker], git commit or '') of the running code."""
    from ... import __version__
    commit, dirty = "", ""
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip()
        if commit:
            st = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--",
                                 "loadcarriage_ros", "config"], capture_output=True, text=True,
                                timeout=10).stdout
            if st.strip():
                diff = subprocess.run(["git", "-C", str(REPO), "diff", "HEAD", "--",
                                       "loadcarriage_ros", "config"], capture_output=True,
                                      timeout=10).stdout
                dirty = "+dirty." + hashlib.sha256(diff + st.encode()).hexdigest()[:10]
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__ + dirty, commit


def _sources(spec: TrialSpec) -> dict[str, dict[str, str]]:
    out = {}
    files = dict(spec.files)
    if spec.bag:
        files["bag"] = spec.bag
    for role, p in sorted(files.items()):
        if not Path(p).exists():
            raise DataError(f"{p}: {role} file not found")
        out[role] = {"file": Path(p).name, "sha256": path_sha256(p)}
    return out


def input_hash(spec: TrialSpec, man: Manifest, sources: Mapping, code: tuple[str, str]) -> str:
    """Content hash of one trial task: sources' bytes, the trial spec without its paths, the
    conditions, tasks and their parameters, the config files' bytes and the code version."""
    cfgs = {k: path_sha256(p) for k, p in (("pipeline", man.pipeline_config),
                                           ("pack", man.pack_config)) if p}
    doc = {"sources": sources, "id": spec.id, "mass": spec.mass, "variant_of": spec.variant_of,
           "scale_mass": spec.scale_mass, "resample_hz": spec.resample_hz, "study": man.study,
           "tasks": list(man.tasks), "pack_masses": list(man.pack_masses),
           "suspensions": [list(s) for s in man.suspensions],
           "optimize": man.optimize if "optimize" in man.tasks else None,
           "configs": cfgs, "code": list(code),
           "write_bags": man.write_bags and "convert" in man.tasks}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


__all__ = ["path_sha256", "code_version", "input_hash"]
