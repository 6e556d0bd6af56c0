"""`loadcarriage report` with the plate comparison: the sections issue 16 asked for exist and their
numbers are the data files' (sweep.csv of both conventions, plates/mee.csv)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from loadcarriage_ros.cli import main
from loadcarriage_ros.io.tables import read_csv

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
DATA = REPO.parent / "shared" / "data" / "gait2354"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    if not (DATA / "subject01_walk1_grf.mot").exists():
        pytest.skip(f"../shared/data not found: {DATA}")
    pytest.importorskip("rosbags")
    out = tmp_path_factory.mktemp("report")
    rc = main(["report", "--bag", str(BAG), "--output", str(out),
               "--plate-markers", str(DATA / "subject01_walk1.trc"),
               "--plate-static", str(DATA / "subject01_static.trc"),
               "--plate-map", str(REPO / "config" / "markers_gait2354.yaml"),
               "--plate-grf", str(DATA / "subject01_walk1_grf.mot")])
    assert rc == 0
    return out, (out / "report.md").read_text()


def test_sections_and_figures(report):
    out, text = report
    for head in ("### 3b. The same grid in the paper's unloaded-spring convention",
                 "## 5. Sensitivity to the unknown K0", "How far the paper's < 1 % holds",
                 "## 6. Kinematics-only against plate-driven MEE"):
        assert head in text, head
    for ref in set(re.findall(r"\]\((figures/[^)]+\.png)\)", text)):
        assert (out / ref).is_file(), ref
    # the old, untrue sentence is gone; the joints that change are named from the data
    assert "work at the waist, shoulders and legs" not in text
    assert "Which joints change" in text


def test_grid_numbers_are_the_csv_rows_of_both_conventions(report):
    out, text = report
    fixed = read_csv(out / "report_data" / "paper" / "sweep.csv")
    unl = read_csv(out / "report_data" / "paper_unloaded" / "sweep.csv")
    assert {r["position_convention"] for r in fixed if r["loaded"]} == {"loaded"}
    assert {r["position_convention"] for r in unl if r["loaded"]} == {"unloaded"}
    for rf in (r for r in fixed if r["role"] == "grid"):
        ru = next(r for r in unl if r["label"] == rf["label"])
        line = (f"| {100 * rf['k']:g} | {100 * rf['zeta']:g} | {rf['mee_mean_J']:.1f} | "
                f"{ru['mee_mean_J']:.1f} | {1000 * rf['pack_position_m']:.0f} | "
                f"{1000 * ru['pack_position_m']:.0f} |")
        assert line in text, line


def test_plate_table_is_the_mee_csv(report):
    out, text = report
    rows = read_csv(out / "report_data" / "plates" / "mee.csv")
    lin = [r for r in rows if r["rule"].startswith("linear")]
    assert len(lin) == 12
    for r in lin:
        assert f"| {r['joint']} | {r['plates_J']:.1f} | {r['kinematics_J']:.1f} |" in text
    tot_p = sum(r["plates_J"] for r in lin)
    tot_k = sum(r["kinematics_J"] for r in lin)
    assert f"**{tot_p:.1f}**" in text and f"**{tot_k:.1f}**" in text
