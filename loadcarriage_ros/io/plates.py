"""Measured force plates of a trial, per foot, whatever file holds them (no rclpy).

One entry point, :func:`measured_plates`: an OpenSim GRF .mot/.sto (columns through an
ExternalLoads XML, io/external_loads.py, or a recognised column scheme, io/opensim.py), a C3D's
plates (io/c3d.py; each plate given to the foot whose markers stand on it,
io/segments.assign_plates_to_feet, and summed per foot), or the marker trial's own C3D plates.
A new plate format is a reader in io/ returning ``io.opensim.ForcePlateData`` plus one branch
here. Used by ``loadcarriage validate`` and ``report``, the leave-one-trial-out study and the
cohort study.
"""

from __future__ import annotations


def measured_plates(trial, grf_path=None, external_loads=None):
    """Per-foot sagittal plates (names r, l) for a trial: an OpenSim GRF .mot (columns through
    ``external_loads``, an ExternalLoads XML found beside it, or a recognised column scheme;
    ``meta["columns_from"]`` says which), a C3D's plates (assigned to the feet from the foot
    markers), or the trial's own C3D plates."""
    from pathlib import Path

    from ..core.errors import DataError
    from .opensim import read_grf_mot
    from .segments import assign_plates_to_feet, forceplates_to_sagittal, plates_by_foot
    from .trial import read_markers

    mmap = trial.marker_map
    if grf_path is not None:
        p = Path(grf_path)
        if not p.is_file():
            raise DataError(f"{p}: --grf file not found")
        ext = p.suffix.lower()
        if ext in (".mot", ".sto"):
            from .external_loads import find_external_loads
            xml = external_loads
            if xml is not None and not Path(xml).is_file():
                raise DataError(f"{xml}: --external-loads file not found")
            if xml is None:
                xml = find_external_loads(p)
            return forceplates_to_sagittal(read_grf_mot(p, up=mmap.up, external_loads=xml),
                                           mmap)
        if external_loads is not None:
            raise DataError(f"{external_loads}: --external-loads applies to a GRF .mot, not to "
                            f"{p.name}")
        if ext != ".c3d":
            raise DataError(f"{p}: --grf must be an OpenSim .mot or a .c3d (got {ext!r})")
        _, plates = read_markers(p, "grf")
        if plates is None:
            raise DataError(f"{p}: the C3D has no force plates (FORCE_PLATFORM:USED = 0)")
    else:
        plates = trial.plates
        if plates is None:
            raise DataError(f"{trial.sources['markers']}: no --grf given and the marker file "
                            f"holds no force plates")
    from .segments import plate_contacts
    report = plate_contacts(plates, trial.markers, mmap, trial.static)
    assignment = {p: r["foot"] for p, r in report.items()}
    if not any(v is not None for v in assignment.values()):
        raise DataError(f"{plates.source}: no plate could be given to a foot (assignment "
                        f"{assignment})")
    out = plates_by_foot(forceplates_to_sagittal(plates, mmap), assignment)
    # a foot standing only partly on a plate (an endpoint outside its outline): that contact
    # is not a whole-foot measurement (validation leaves the stance out, counted)
    out.meta["partial_contacts"] = [
        (r["foot"], r["on"], r["off"],
         f"plate {p}: the foot's heel/toe outside the plate outline in "
         f"{100 * (1 - r['inside']):.0f} % of its loaded frames")
        for p, r in report.items()
        if r["foot"] is not None and not r["clean"] and r["on"] is not None]
    out.meta["columns_from"] = (f"plates of {Path(plates.source).name} assigned to the feet "
                                f"from the foot markers: "
                                + ", ".join(f"plate {p} -> {f}" for p, f in assignment.items()))
    return out


__all__ = ["measured_plates"]
