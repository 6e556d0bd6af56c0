"""`loadcarriage figures` and `loadcarriage report` on a small sweep of the bundled trial:
the PNG files exist, are PNGs of the documented pixel size and are not blank; the report holds
every section and its figures; bad arguments give one-line errors and exit 2."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.studies.sweep import figures
from loadcarriage_ros.cli import main

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    if not BAG.is_dir():
        pytest.skip(f"bundled bag not found: {BAG}")
    pytest.importorskip("rosbags")
    out = tmp_path_factory.mktemp("sweep")
    rc = main(["sweep", "--bag", str(BAG), "--k", "0.4,1.0", "--zeta", "0.15,0.3",
               "--history", "1.0:0.05,0.4:0.05", "--output", str(out)])
    assert rc == 0
    return out


def test_figures_written_with_the_right_size(small_sweep, tmp_path):
    import matplotlib.image as mpimg

    out = tmp_path / "fig"
    rc = main(["figures", "--sweep", str(small_sweep), "--output", str(out),
               "--compare", "0.4:0.05,1.0:0.05"])
    assert rc == 0
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == sorted(f"report_{n}.png" for n in figures.FIGURES)
    for p in out.glob("*.png"):
        wide = p.name == "report_fig9_mee.png"
        size = figures.FIGSIZE_WIDE if wide else figures.FIGSIZE
        assert _png_size(p) == (round(size[0] * figures.DPI), round(size[1] * figures.DPI)), p
        assert p.stat().st_size > 20_000, p      # curves, labels: not an empty canvas
        img = mpimg.imread(p)[..., :3]
        dark = (img.mean(axis=-1) < 0.5).mean()  # share of dark (ink) pixels
        assert 0.005 < dark < 0.5, (p, dark)


def test_figures_errors_exit_2(small_sweep, tmp_path, capsys):
    rc = main(["figures", "--sweep", str(tmp_path / "nothing"), "--output", str(tmp_path / "f")])
    assert rc == 2 and "no such sweep folder" in capsys.readouterr().err
    # a set whose history was not written
    rc = main(["figures", "--sweep", str(small_sweep), "--output", str(tmp_path / "f"),
               "--compare", "0.7:0.05"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "k0.7_z0.05" in err, err
    rc = main(["figures", "--sweep", str(small_sweep), "--output", str(tmp_path / "f"),
               "--reference", "1.0"])
    assert rc == 2 and "K:ZETA" in capsys.readouterr().err


def test_report_one_command(tmp_path):
    if not BAG.is_dir():
        pytest.skip(f"bundled bag not found: {BAG}")
    pytest.importorskip("rosbags")
    rc = main(["report", "--bag", str(BAG), "--output", str(tmp_path)])
    assert rc == 0
    text = (tmp_path / "report.md").read_text()
    for head in ("## 1. Pack motion", "## 2. Ground reactions", "## 3. Mechanical energy",
                 "## 4. Pack load and joint forces", "## 5. Sensitivity to the unknown K0",
                 "## Why the numbers differ", "same kinematics"):
        assert head in text, head
    for ref in set(__import__("re").findall(r"\]\((figures/[^)]+\.png)\)", text)):
        assert (tmp_path / ref).is_file(), ref
    assert (tmp_path / "report_data" / "paper" / "sweep.csv").is_file()
    from loadcarriage_ros.io.tables import read_csv
    rows = read_csv(tmp_path / "report_data" / "paper" / "sweep.csv")
    assert len(rows) == 1 + 20 + 3      # unloaded, 5 x 4 grid, k 0.4, 0.7, 1.0 at zeta 5 %
    assert all(np.isfinite(r["mee_mean_J"]) for r in rows)
    # every MEE number of the report's grid table is a row of the CSV
    grid_mee = {f"{r['mee_mean_J']:.1f}" for r in rows if r["role"] == "grid"}
    assert all(f"| {v} |" in text for v in grid_mee)
