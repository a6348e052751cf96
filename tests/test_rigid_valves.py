"""The rigid backend labels its cycles, reads its metrics and drives its TCPAs with the
reduced model's functions: the same statements hold on it (phases that follow the valves,
Eq. F9 at every current)."""

import pytest

from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import simulate_rigid
from softventricle.models.physics.simulate import simulate


@pytest.mark.parametrize("mode", ["one-way", "two-way"])
@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_rigid_phases_and_metrics_follow_the_valves(preset, mode, phases_follow_the_valves):
    phases_follow_the_valves(simulate_rigid(get_preset(preset), mode=mode))


@pytest.mark.parametrize("I", [0.45, 0.425, 0.40])
def test_one_way_thermal_drive_is_the_eq_f9_template_at_every_current(I):
    """One-way, the plate follows the reduced model's thermal drive; at every current the cycle
    is Eq. F8 × F9's within 1 % in SV and peak actuation pressure."""
    params = with_overrides(get_preset("tcpa"), {"I": I})
    template = simulate(with_overrides(params, {"drive": "template"}))
    rigid = simulate_rigid(params, mode="one-way")
    assert rigid.metrics["SV"] == pytest.approx(template.metrics["SV"], rel=0.01)
    assert rigid.trace.P_act.max() == pytest.approx(template.trace.P_act.max(), rel=0.01)
