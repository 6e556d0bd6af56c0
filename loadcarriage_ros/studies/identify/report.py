"""The texts of an identification: the identified pack's YAML and the human-readable report."""

from __future__ import annotations

import math
from typing import Sequence

from ...core.pack import PackModel
from .fit import COND_MAX, TERMS, Identification


def identified_pack_yaml(ident: Identification, model: PackModel, sources: Sequence[str]) -> str:
    """A pack YAML (schema of config/pack.yaml, read by PackModel.from_yaml) with the identified
    suspension and a comment block summarising the identification."""
    import yaml
    lines = ["# Pack identified by `loadcarriage identify` from " + ", ".join(map(str, sources)),
             f"# terms {', '.join(ident.terms)}; {len(ident.tests)} tests, {ident.harmonics} "
             f"harmonics, chi^2/dof {ident.chi2:.3g}, dof {ident.dof}, condition number "
             f"{ident.cond:.3g}"]
    for tm in ident.terms:
        lines.append(f"#   {tm} = {ident.coef[tm]:.6g} +- {ident.sigma[tm]:.2g}")
    L = ident.linear
    lines.append(f"# equivalent linear at static equilibrium: K = {L['K']:.4g} +- {L['K_sigma']:.2g} "
                 f"N/m, zeta = {L['zeta']:.3f} +- {L['zeta_sigma']:.2g}, f_n = {L['f_n']:.3f} +- "
                 f"{L['f_n_sigma']:.2g} Hz")
    doc = {"pack": {"mass": model.mass, "inertia": model.inertia, "d_x": model.d_x,
                    "d_y": model.d_y, "position": model.position},
           "suspension": {"K0": model.K0, **{tm: float(getattr(model, tm)) for tm in TERMS},
                          "travel": model.travel, "stop_stiffness": model.stop_stiffness},
           "straps": {"shoulder_y": model.straps.shoulder_y, "hip_y": model.straps.hip_y,
                      "hip_tangential_share": model.straps.hip_tangential_share}}
    return "\n".join(lines) + "\n" + yaml.safe_dump(doc, sort_keys=False)


def report_text(ident: Identification) -> str:
    """Human-readable report: coefficients +- sigma, per-test quality, equivalents, notes."""
    out = [f"suspension fit: terms {', '.join(ident.terms)}; {len(ident.tests)} tests, "
           f"{ident.harmonics} harmonics; harmonic residual RMS {ident.s:.3g} N, chi^2/dof "
           f"{ident.chi2:.3g}, dof {ident.dof}, "
           f"condition number {ident.cond:.3g} (limit {COND_MAX:.0e})"]
    units = {"a1": "N/m", "a2": "N/m^2", "a3": "N/m^3", "b1": "N s/m", "b2": "N s^2/m^2",
             "b3": "N s^3/m^3", "c1": "kg", "c2": "kg s^2/m", "c3": "kg s^4/m^2"}
    for tm in ident.terms:
        v, s = ident.coef[tm], ident.sigma[tm]
        out.append(f"  {tm} = {v:12.6g} +- {s:.3g} {units[tm]}  ({100 * s / abs(v) if v else math.inf:.2g} %)")
    L = ident.linear
    out.append(f"equivalent linear (static equilibrium u_s = {1e3 * L['u_static']:.2f} mm): "
               f"K = {L['K']:.5g} +- {L['K_sigma']:.3g} N/m, zeta = {L['zeta']:.4f} +- "
               f"{L['zeta_sigma']:.2g}, f_n = {L['f_n']:.4f} +- {L['f_n_sigma']:.2g} Hz")
    out.append("per test:  id  f[Hz]  periods  A_man[mm]  |u|[mm]  R2  RMS[N]  RMS[% dyn]  "
               "R2_harm  K_dyn[N/m]  C_eq[Ns/m]  K_eq[N/m]")
    for q in ident.tests:
        out.append(f"  {q.name:>6} {q.f:6.3f} {q.periods:5d} {1e3 * q.amp_mannequin:9.3f} "
                   f"{1e3 * q.amp_u:8.3f} {q.r2:7.4f} {q.rms:7.3f} {q.rms_pct:7.2f} "
                   f"{q.r2_harmonic:9.6f} {q.k_dynamic:10.1f} {q.c_equivalent:9.2f} {q.k_equivalent:10.1f}")
    lc = ident.load_cell
    if lc:
        out.append(f"load cell check: mannequin mass {lc['mannequin_mass']:.3f} +- "
                   f"{lc['mannequin_mass_sigma']:.2g} kg, pack mass {lc['pack_mass']:.3f} +- "
                   f"{lc['pack_mass_sigma']:.2g} kg (given {ident.pack_mass:g} kg)")
    for n in ident.notes:
        out.append(f"note: {n}")
    return "\n".join(out)


__all__ = ["identified_pack_yaml", "report_text"]
