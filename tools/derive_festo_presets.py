"""Write the Festo presets festo-dmsp-10, -20, -40 from the catalog force maps (issue 12).

DMSP-20 and DMSP-40: fitted to their catalog curves (famsim.catalog.preset_fit, the models of
famsim.catalog.PRESET_MODELS: the DMSP-20 with the end region and the tube's C20, the DMSP-40
Gaylord's cylinder with C20; braid angle fitted, on lengths and forces together, the DMSP-20's
misread 200 kPa point left out: famsim.catalog.SUSPECT_POINTS), the fit's accuracy in the comments. DMSP-10 (no curve): the DMSP-20's constants at a 10 mm bore,
and the braid angle solved for Festo's 630 N at 600 kPa (famsim.catalog.scaled_dmsp10).
Run: python tools/derive_festo_presets.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from famsim.catalog import (  # noqa: E402
    PRESET_MODELS,
    SUSPECT_POINTS,
    catalog,
    held_out_prediction,
    preset_fit,
    scaled_dmsp10,
    start_document,
)
from famsim.config import document_to_toml  # noqa: E402
from famsim.forcemap import force_map_accuracy  # noqa: E402
from famsim.identify import fitted_document  # noqa: E402

PRESETS = ROOT / "src" / "famsim" / "presets"
RATED_STOP = "50 mm"  # Festo's rated maximum contraction, 25 % of the presets' 200 mm nominal length


def _interval_lines(fit) -> list[str]:  # noqa: ANN001
    lines = []
    for e in fit.estimates.values():
        unit = f" {e.unit}" if e.unit else ""
        if e.name == "braid_angle":
            lines.append(
                f"  theta0 = {math.degrees(e.value):.4f} deg, 95% [{math.degrees(e.low):.4f}, "
                f"{math.degrees(e.high):.4f}] deg"
            )
        else:
            lines.append(f"  {e.name} = {e.value:.5g}{unit}, 95% [{e.low:.5g}, {e.high:.5g}]{unit}")
    return lines


def main() -> None:
    fits = {}
    for muscle in ("festo-dmsp-20", "festo-dmsp-40"):
        fit = preset_fit(muscle)
        fits[muscle] = fit
        a = fit.accuracy
        held = held_out_prediction(muscle)
        end_model, second_order, _ = PRESET_MODELS[muscle]
        suspects = SUSPECT_POINTS.get(muscle, ())
        everything = force_map_accuracy(fit.plant, [catalog(muscle)])
        left_out = (
            [
                "  left out as misread (famsim.catalog.SUSPECT_POINTS): "
                + ", ".join(f"{kpa:g} kPa at {relative:.0%}" for kpa, relative in suspects)
                + f"; with it: max {everything.max_force_percent:.2f}% of max force, "
                f"{everything.max_stroke_percent:.2f}% of stroke",
            ]
            if suspects
            else []
        )
        header = [
            f"famsim preset {muscle}: written by tools/derive_festo_presets.py, fitted by famsim.catalog.preset_fit",
            f"to the Festo catalog force map famsim/data/festo/{muscle[6:].replace('-', '')}_catalog.csv",
            f"(end model {end_model}, tube Mooney-Rivlin with C3{' and C20' if second_order else ''}; fitted: "
            f"{', '.join(fit.estimates)}; on lengths and forces). Accuracy:",
            f"  max {a.max_force_percent:.2f}% of max force {a.max_force:.0f} N (RMS {a.rms_force_percent:.2f}%);",
            f"  max {a.max_stroke_percent:.2f}% of stroke (0.25 L0) on the P > 0 curves (P = 0: flat, force only);",
            "  per pressure [kPa]: "
            + ", ".join(
                f"{s.pressure / 1e3:.0f}: "
                + (f"{s.max_stroke_percent:.1f}% stroke / " if s.pressure > 0 else "")
                + f"{s.max_force_percent:.1f}% force"
                for s in a.series
            ),
            *left_out,
            "  the muscle would contract past Festo's rated 25% at high pressure (the catalog's own 600 kPa force at",
            "  25% is still positive): geometry.contraction_stop holds it at 0.25 L0, as Festo's rating asks.",
            f"  fitted on 5 curves, the {held['held_out_kpa']} kPa curves predicted within "
            f"{held['held_out_max_percent_of_stroke']:.1f}% of stroke, {held['held_out_max_percent_of_max_force']:.1f}% of force.",
            "The issue's target, 3% of stroke and 3% of max force: "
            + ("met." if a.within_target else "not met (see famsim reproduce, Festo section, for why)."),
            "Fitted constants (95% intervals):",
            *_interval_lines(fit),
        ]
        document = fitted_document(start_document(muscle, end_model, second_order=second_order), fit, muscle)
        document["preset"]["description"] = start_document(muscle)["preset"]["description"]
        document["geometry"]["contraction_stop"] = RATED_STOP
        (PRESETS / f"{muscle}.toml").write_text(
            document_to_toml(document, "\n".join(header)), encoding="utf-8"
        )
        print(f"wrote {muscle}: {a.summary()}")
    dmsp10, angle = scaled_dmsp10(fits["festo-dmsp-20"].plant)
    end_model, second_order, _ = PRESET_MODELS["festo-dmsp-20"]
    document = fitted_document(
        start_document("festo-dmsp-20", end_model, second_order=second_order),
        fits["festo-dmsp-20"],
        "festo-dmsp-10",
    )
    document["geometry"]["relaxed_diameter"] = "10 mm"
    document["geometry"]["braid_angle"] = f"{math.degrees(angle):.6g} deg"
    document["tube"]["wall_thickness"] = f"{dmsp10.tube.wall_thickness * 1e3:.6g} mm"
    document["valve"]["max_area"] = "0.5 mm^2"
    document["geometry"]["contraction_stop"] = RATED_STOP
    document["preset"]["description"] = (
        "Festo DMSP-10 fluidic muscle (10 mm bore, 630 N at 600 kPa), scaled from "
        "the DMSP-20 fit (no catalog curve)."
    )
    header = [
        "famsim preset festo-dmsp-10: written by tools/derive_festo_presets.py. No catalog curve: the DMSP-20 fit's",
        "tube constants (C1, C2, C3, C20: intensive) and end region (a fraction of the bore's area, of L0) at a",
        "10 mm bore with half the DMSP-20's wall, and the braid angle",
        f"solved ({math.degrees(angle):.3f} deg) so that the force at L0 and 600 kPa is Festo's 630 N. Accuracy unknown:",
        "no data to compare with.",
    ]
    (PRESETS / "festo-dmsp-10.toml").write_text(
        document_to_toml(document, "\n".join(header)), encoding="utf-8"
    )
    print("wrote festo-dmsp-10")


if __name__ == "__main__":
    main()
