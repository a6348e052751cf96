"""Shared test set-up: the GL backend, and the checks several modules make of a cycle."""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from softventricle.models.physics import awk3  # noqa: E402
from softventricle.models.physics.awk3 import PHASES  # noqa: E402


def cyclic_order(phase):
    """The phases of a periodic trace in the order they come, each run once, starting at IVC."""
    runs = [p for i, p in enumerate(phase) if i == 0 or p != phase[i - 1]]
    if len(runs) > 1 and runs[0] == runs[-1]:
        runs = runs[:-1]
    k = runs.index("IVC") if "IVC" in runs else 0
    return runs[k:] + runs[:k]


def ejected_volume(tr):
    """∫Q_out dt over the cycle (mL), the trapezoid over the distinct sample times."""
    t, i = np.unique(tr.t, return_index=True)
    return float(np.trapezoid(tr.Q_out[i], t))


def assert_phases_follow_the_valves(r, sv_rel=5e-3):
    """The valve statements on any backend's cycle result: labels, closures, SV and ESP."""
    NO_FLOW_ML_S = awk3.NO_FLOW_ML_S
    tr, h = r.trace, r.params.hydraulics
    ph = np.asarray(tr.phase)
    assert np.all(tr.Q_in[np.isin(ph, ["IVC", "ejection", "IVR"])] <= NO_FLOW_ML_S)
    assert np.all(tr.Q_out[np.isin(ph, ["IVC", "IVR", "filling"])] <= NO_FLOW_ML_S)
    assert np.all(np.isin(ph[tr.Q_in > NO_FLOW_ML_S], ["filling"]))
    assert np.all(np.isin(ph[tr.Q_out > NO_FLOW_ML_S], ["ejection"]))
    assert cyclic_order(ph) == list(PHASES)
    m = r.metrics
    assert m["SV"] == pytest.approx(ejected_volume(tr), rel=sv_rel)
    assert m["ESP"] >= h.P_th - 0.1
    assert m["EDV"] == pytest.approx(tr.V.max(), abs=1e-3 * m["SV"])  # nothing enters after the inlet shuts
    assert m["ESV"] == pytest.approx(tr.V.min(), abs=1e-3 * m["SV"])  # nothing leaves after the outlet shuts


@pytest.fixture
def phases_follow_the_valves():
    """:func:`assert_phases_follow_the_valves`, for the reduced-order and the rigid tests."""
    return assert_phases_follow_the_valves

