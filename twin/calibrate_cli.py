"""``braille-calibrate``: fit the gel model to a real sensor's force–indentation presses.

    braille-calibrate                                    # the shipped Xense G1 presses → outputs/calibrate
    braille-calibrate data=my_presses.json name=mygel out_dir=outputs/mygel
    braille-calibrate 'fit=[gel_modulus_mpa,gel_stiffening]' first_contact_n=0   # a rigid, aligned rig
    braille-calibrate 'fit=[gel_modulus_mpa,gel_stiffening,gel_thickness_mm]' 'indenters=[circle_r3,circle_r5]'
    braille-calibrate data=other_presses.json 'fit=[]' rig_file=shipped   # check the shipped gel, fit nothing

Writes ``calibration.json`` (parameters, rig, errors, per-indenter exponents, pooled fits, every
press), ``calibration.md``, ``curves.png``, ``gel_fit.json`` (the summary in the format of the
shipped ``twin/assets/gel_fit.json``, which is this file of a run with the defaults) and
``sensor/<name>.yaml``, the fitted gel as a config group the other apps accept:
``braille-press --config-dir <out_dir> +sensor@twin.sensor=<name>`` (the same for
``braille-collect`` and ``braille-read``).
"""

from __future__ import annotations

from pathlib import Path

from common.app import hydra_main, resolve_path
from common.io import atomic_write_bytes, atomic_write_json
from twin.calibration import curves_figure, fit, load_presses, shipped_summary, table_markdown
from twin.config import CalibrateAppConfig


def _run(app: CalibrateAppConfig, out: Path) -> None:
    data = app.resolved_data()
    indenters = load_presses(data, app.indenters)
    rep = fit(indenters, app.sensor, app.window, list(app.fit), app.rig(), base=Path(data).parent,
              weights=app.weights)
    rep["data"] = str(data)
    atomic_write_json(out / "calibration.json", rep, sort_keys=False)
    atomic_write_bytes(out / "calibration.md", table_markdown(rep).encode("utf-8"))
    made_by = f"braille-calibrate (data {data}; fit {', '.join(app.fit)}; weights {rep['weights']})"
    atomic_write_json(out / "gel_fit.json", shipped_summary(rep, made_by), sort_keys=False)
    if app.plot:
        curves_figure(rep, indenters, out / "curves.png")
    lines = [f"# braille-calibrate: {app.name}, fitted to {data}", "# use: --config-dir <this folder's parent> "
             f"+sensor@twin.sensor={app.name}"] + [f"{k}: {v}" for k, v in rep["sensor"].items()]
    atomic_write_bytes(out / "sensor" / f"{app.name}.yaml", ("\n".join(lines) + "\n").encode("utf-8"))
    s = rep["sensor"]
    how = "fitted" if app.fit else "given (fit=[]: nothing fitted)"
    print(f"{how}: E = {s['gel_modulus_mpa']} MPa, ν = {s['gel_poisson']}, t = {s['gel_thickness_mm']} mm, "
          f"ζ = {s['gel_stiffening']}; rig {rep['rig_stiffness_n_per_mm'] or '∞'} N/mm, tilt {rep['rig_tilt_deg']}°, "
          f"first contact {rep['first_contact_n']} N + {rep['rig_contact_offset_mm']} mm")
    print(f"mean absolute error {rep['mae_pct']} %, largest exponent error {rep['max_abs_exponent_error']}, "
          f"pooled real {rep['pooled_real']} vs simulated {rep['pooled_sim']}")
    print(f"wrote {out / 'calibration.json'}, {out / 'calibration.md'} and {out / 'sensor' / (app.name + '.yaml')}"
          f"; use it with --config-dir {resolve_path(out)} +sensor@twin.sensor={app.name}")


main = hydra_main("calibrate", CalibrateAppConfig, _run, __name__)

if __name__ == "__main__":
    main()
