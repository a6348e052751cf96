"""The paper's P–V panels as this model predicts them (``ventricle figures``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from softventricle.models.physics.parameters import PARAMETERS, get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.wk3 import compare_volume
from softventricle.scripts import plots


@dataclass(frozen=True)
class Panel:
    """One panel: a preset, a swept parameter and its values, extra settings."""

    name: str
    preset: str
    param: str
    values: tuple
    title: str
    base: dict = field(default_factory=dict)
    label_scale: float = 1.0
    label_unit: str = ""


PANELS: tuple[Panel, ...] = (
    Panel("fig4b_sea_preload", "sea", "x_ED", (0.015, 0.0175, 0.020), "Fig. 4b SEA preload (x_ED)",
          label_scale=1e3, label_unit="mm"),
    Panel("fig4c_sea_afterload", "sea", "R2_scale", (0.5, 1.0, 2.0, 4.0), "Fig. 4c SEA afterload (R2 scale)"),
    Panel("fig4d_sea_parallel_springs", "sea", "phi_M", (0, 2, 4), "Fig. 4d SEA parallel springs φ_M"),
    Panel("fig4e_sea_external_load", "sea", "F_ext", (0.0, 5.0, 10.0), "Fig. 4e SEA external load F_ext",
          label_unit="N"),
    Panel("fig6d_tcpa_afterload", "tcpa", "R2_scale", (1.0, 2.0, 4.0), "Fig. 6d TCPA afterload (R2 scale)"),
    Panel("fig6e_tcpa_modules", "tcpa", "phi_M", (2, 4, 6, 8), "Fig. 6e TCPA modules φ_M (F_ext = 5 N)"),
    Panel("fig6e_tcpa_modules_heavy_load", "tcpa", "phi_M", (3, 5, 9, 13, 19),
          "Fig. 6e TCPA modules φ_M at F_ext = 25 N: stroke work peaks", base={"F_ext": 25.0}),
    Panel("fig6f_tcpa_external_load", "tcpa", "F_ext", (0.0, 5.0, 10.0, 20.0),
          "Fig. 6f TCPA external load F_ext (φ_M = 8)", base={"phi_M": 8}, label_unit="N"),
    Panel("figS5c_sea_pwm", "sea", "PWM", (255, 232), "Fig. S5c SEA PWM duty"),
    Panel("figS6b_tcpa_current", "tcpa", "I", (0.45, 0.425, 0.40), "Fig. S6b TCPA heating current I",
          label_unit="A"),
)


def make_figures(out_dir: str | Path, progress: bool = True, panels: tuple[Panel, ...] = PANELS,
                 wk3: bool = True) -> list[Path]:
    """Write ``panels`` (default every panel of :data:`PANELS`) and, with ``wk3``, Fig. 3c as PNGs into ``out_dir``.

    The directory must exist; each PNG is written atomically once its simulations are done.
    """
    out = Path(out_dir)
    written: list[Path] = []
    for panel in tqdm(panels, desc="figures", disable=not progress):
        base = with_overrides(get_preset(panel.preset), panel.base)
        loops = []
        for v in panel.values:
            r = simulate(with_overrides(base, {panel.param: v}))
            label = f"{v * panel.label_scale:g} {panel.label_unit}".strip()
            loops.append((label, r.trace))
        unit = PARAMETERS[panel.param].unit if panel.param in PARAMETERS else ""
        legend = f"{panel.param} ({panel.label_unit or unit})" if (panel.label_unit or unit) else panel.param
        written.append(plots.plot_loops(loops, out / f"{panel.name}.png", panel.title, legend))
    if not wk3:
        return written
    r = simulate(get_preset("sea"))
    comp = compare_volume(r.trace, r.params.hydraulics)
    written.append(plots.plot_wk3(comp, r.trace, r.params.chamber.A_c, out / "fig3c_wk3_vs_awk3.png",
                                  "Fig. 3c: WK3 (pressure in) vs AWK3 (actuator force in), SEA preset"))
    return written
