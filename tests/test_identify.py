"""Parameter identification from measured traces: recovery, identifiability, calibrated intervals."""

import json

import numpy as np
import pytest

from softventricle.models.design import identify as ident
from softventricle.models.design.scaleout import EvalOptions, evaluate_sets
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.scripts.cli import main


def perturbed(preset: str, seed: int):
    """A 'measured' ventricle: every fitted parameter moved by −25 … +30 % from the preset."""
    base = get_preset(preset)
    rng = np.random.default_rng(seed)
    truth = {n: base.get(n) * float(rng.uniform(0.75, 1.3)) for n in ident.FIT_NAMES}
    return base, truth


def test_sensor_adapter_reads_the_two_valve_flows():
    tr = simulate(get_preset("tcpa")).trace
    ch = ident.trace_channels(tr)
    assert np.all(ch.Q_out >= 0) and np.all(ch.Q_in >= 0)
    assert not np.any((ch.Q_out > 0) & (ch.Q_in > 0))  # passive valves: never both open
    np.testing.assert_array_equal(ch.Q_out - ch.Q_in, tr.Q)
    # the integrated net flow returns the volume trace (trapezoidal, 10 ms samples)
    m = ident.synthetic_measurement(get_preset("tcpa"), noise=0.0)
    V = ident.measured_volume(m, float(tr.V[0]))
    assert np.max(np.abs(V - np.interp(m.t, tr.t, tr.V))) < 0.02


def _recovers(preset: str, seed: int):
    base, truth = perturbed(preset, seed)
    m = ident.synthetic_measurement(with_overrides(base, truth), noise=0.01, seed=seed)
    fit = ident.identify(m, base)
    assert fit.success and not fit.flat_directions
    for n in ident.FIT_NAMES:
        assert fit.values[n] == pytest.approx(truth[n], rel=0.05), n
        assert 0 < fit.sd[n] < 0.05 * fit.values[n]
    return fit


@pytest.mark.slow  # identification with the reference solver: hundreds of periodic solves
def test_tcpa_fit_recovers_known_parameters_from_noisy_traces():
    _recovers("tcpa", 1)


@pytest.mark.slow
def test_sea_fit_recovers_known_parameters_from_noisy_traces():
    _recovers("sea", 2)


@pytest.mark.slow  # identification with the reference solver; the never-ejecting physics is fast in test_bad_inputs
def test_a_valve_that_never_opens_leaves_only_the_two_time_constants_identified():
    """With P_th above every pressure reached nothing flows out, so in the periodic state nothing
    flows in either (the chamber has filled until the inlet stops opening): R2, P_th and R4 have
    no effect on the data. With no flow, Eq. 7 is R1·C1·dP/dt = P_wall − P and Eq. 13 is
    dP/dt = dP_wall/dt − (P − P_wall)/(R3·C2): only the products act. The fit, started away
    from the truth, says exactly that: no parameter identified on its own, the ratios R1/C1 and
    R3/C2 flat, and the two time constants recovered from the pressure trace."""
    truth = with_overrides(get_preset("tcpa"), {"P_th": 100.0})
    m = ident.synthetic_measurement(truth, noise=0.01, seed=4)
    assert m.Q_out.max() == 0.0 and m.Q_in.max() < 1e-9  # the periodic pressure touches P_ref, no more
    start = with_overrides(truth, {"R1": 1.3 * truth.get("R1"), "R3": 1.25 * truth.get("R3"),
                                   "C2": 0.9 * truth.get("C2")})
    fit = ident.identify(m, start)
    for n in ident.FIT_NAMES:
        assert fit.identifiable[n] is False and fit.values[n] is None and fit.sd[n] is None
        assert any(n in d["parameters"] for d in fit.flat_directions)
    for a, b in (("R1", "C1"), ("R3", "C2")):
        ratio = [d["parameters"] for d in fit.flat_directions if set(d["parameters"]) == {a, b}]
        assert len(ratio) == 1 and ratio[0][a] == pytest.approx(-ratio[0][b], rel=0.02)  # a/b: opposite powers
        product = fit.params.get(a) * fit.params.get(b)
        assert product == pytest.approx(truth.get(a) * truth.get(b), rel=0.02)
    assert fit.to_json()["parameters"]["R2"]["identifiable"] is False


@pytest.mark.slow
def test_sv_interval_covers_the_truth_at_its_stated_rate():
    # 40 noise draws of one ventricle; each fit's 5-95 % SV interval (1,000 samples) vs the true SV
    truth = get_preset("tcpa")
    sv_true = evaluate_sets([truth], EvalOptions(record=False))["SV"][0]
    hits = 0
    for k in range(40):
        m = ident.synthetic_measurement(truth, noise=0.01, seed=100 + k)
        fit = ident.identify(m, truth, solver="batched", dt=0.05)
        lo, hi = ident.propagate_fit(fit, 1000, seed=k, record=False).intervals["SV_interval"]
        hits += lo <= sv_true <= hi
    print(f"90 % SV interval coverage: {hits}/40")
    assert 0.80 <= hits / 40 <= 0.97


@pytest.mark.slow  # `ventricle fit` end to end: identification, 1,000 uncertainty draws, the plot
def test_fit_cli_json_and_plot(tmp_path, capsys):
    base, truth = perturbed("tcpa", 5)
    csv = tmp_path / "meas.csv"
    ident.write_measured_csv(csv, ident.synthetic_measurement(with_overrides(base, truth), 0.01, seed=5))
    png = tmp_path / "fit.png"
    assert main(["fit", str(csv), "--preset", "tcpa", "--json", "--plot", str(png), "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    for n in ident.FIT_NAMES:
        p = d["parameters"][n]
        assert p["unit"] and p["identifiable"] and p["value"] == pytest.approx(truth[n], rel=0.05)
    assert d["uncertainty"]["n_samples"] == 1000
    for k in ("SV_interval", "P_max_interval", "EF_interval", "stroke_work_interval"):
        lo, hi = d[k]
        assert lo < hi
    assert d["SV_interval"][0] < d["metrics"]["SV"] < d["SV_interval"][1]
    assert png.stat().st_size > 20_000


def _write(path, rows):
    path.write_text("\n".join(rows) + "\n")


GOOD = [f"{0.1 * k:.1f},{10 + k},{0.0},{0.5}" for k in range(12)]


@pytest.mark.parametrize(("rows", "fragment"), [
    (["t,P,Q_out"] + [r.rsplit(",", 1)[0] for r in GOOD], "line 1: missing column(s) Q_in"),
    (["t,P,Q_out,Q_in"] + GOOD[:5] + ["0.3,15,0,0.5"] + GOOD[6:], "line 7: t = 0.3 s is not after"),
    (["t,P,Q_out,Q_in"] + GOOD[:3] + ["0.3,NaN,0,0.5"] + GOOD[4:], "line 5: column P: NaN is not a finite number"),
    (["t,P,Q_out,Q_in"] + GOOD[:8] + ["0.8,18,-0.2,0.5"] + GOOD[9:],
     "line 10: column Q_out: -0.2 mL/s is below -0.025 mL/s (the noise floor"),
    (["t,P,Q_out,Q_in"] + GOOD + ["40,12,0,0.5"], "line 14: t = 40 s is outside the cycle [0, 30] s"),
])
def test_malformed_trace_csv_is_one_line_and_writes_nothing(tmp_path, capsys, rows, fragment):
    csv = tmp_path / "bad.csv"
    _write(csv, rows)
    png = tmp_path / "fit.png"
    assert main(["fit", str(csv), "--preset", "tcpa", "--plot", str(png), "--json"]) == 2
    captured = capsys.readouterr()
    assert fragment in captured.err and captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.out == "" and list(tmp_path.iterdir()) == [csv]
