"""`dtof experiment --quick` shows the physics it is about (issue 32): the angle study detects at
normal incidence, the two-target study reports two targets once they are well apart, the pile-up
histograms are in the unit their axis names, and nothing warns.

One quick run of the default studies for the README's sensor (vl53l5cx_8x8, about 8 s on 2
cores) is shared by the tests; each test reads the numbers it checks."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytestmark = pytest.mark.mitsuba

SENSOR = "vl53l5cx_8x8"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """(output folder, warnings raised) of run_experiments(..., quick=True), default studies."""
    from sensors.experiment import run_experiments
    from sensors.mitsuba import backend

    backend.use_variant("llvm_ad_mono")
    out = tmp_path_factory.mktemp("experiment_quick")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        paths = run_experiments(
            out, SENSOR, studies=("ranging", "angle", "pileup", "two_targets", "corner"), quick=True
        )
    assert len(paths) == 5
    return out, caught


def _load(out, study):
    with np.load(out / f"{SENSOR}_{study}.npz") as z:
        return {k: z[k] for k in z.files}


def test_quick_experiment_raises_no_runtime_warning(quick_run):
    """np.nanmean over a zone with no detection warned 'Mean of empty slice' in the ranging study."""
    _, caught = quick_run
    leaked = [f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in caught]
    assert not leaked, leaked


def test_quick_angle_study_detects_at_normal_incidence(quick_run):
    """At 2 m under 1 W/m^2 (beyond the 8x8's reach) every reflectance read detection 0 and the
    range-sigma panel was empty. Now every reflectance is detected at 0 deg, the bright one in
    (nearly) every frame with a measured sigma, and tilting takes the dark one's return away."""
    res = _load(quick_run[0], "angle")
    det, sigma, rho = res["detection_rate"], res["sigma_m"], res["reflectances"]
    assert res["angles_deg"][0] == 0
    bright, dark = int(np.argmax(rho)), int(np.argmin(rho))
    assert det[bright, 0] >= 0.9
    assert np.all(det[:, 0] >= 0.5), det[:, 0]
    assert np.all(np.isfinite(sigma[:, 0])) and np.all(sigma[:, 0] < 0.1)
    assert det[dark, -1] < det[dark, 0]  # 70 deg


def test_quick_two_target_study_reports_two_targets_beyond_the_pulse(quick_run):
    """Two surfaces more than twice the pulse's FWHM apart are two targets in (nearly) every frame;
    closer than the FWHM they are one merged return (the earlier setup reported two in no frame
    at any separation: its far surface was too weak to detect)."""
    res = _load(quick_run[0], "two_targets")
    s, fwhm = res["separations_m"], float(res["pulse_fwhm_m"])
    apart, close = s > 2 * fwhm, s < fwhm
    assert apart.any() and close.any()
    assert np.all(res["two_rate"][apart] >= 0.9), res["two_rate"]
    assert np.all(res["two_rate"][close] <= 0.1), res["two_rate"]
    assert np.all(res["merged_rate"][close] >= 0.5), res["merged_rate"]


def test_quick_pileup_values_are_per_spad_per_cycle(quick_run):
    """The panels say 'per SPAD per bin per cycle': the raw detections are then a probability
    (at most 1; summed over the 256 SPADs they reached 600 and were labelled per cycle), the true
    flux peaks at -ln(1 - p) for the titled p (SPAD selection had capped it at p = 0.28), and
    Coates' estimate recovers it where SPADs are still armed."""
    res = _load(quick_run[0], "pileup")
    p = res["peak_probability"]
    raw, true, cor = res["raw_hist"], res["true_flux"], res["corrected_flux"]
    assert raw.max() <= 1.0
    np.testing.assert_allclose(1 - np.exp(-true.max(axis=1)), p, rtol=0.02)
    assert np.all(res["detections_per_cycle"] <= 1.0)
    low = p <= 0.6  # at 0.9 every SPAD has fired before the peak bin: nothing left to correct
    pk = true.argmax(axis=1)
    np.testing.assert_allclose(cor[low, pk[low]], true[low, pk[low]], rtol=0.05)
    assert np.isnan(cor[p == 0.9, pk[p == 0.9]]).all()


def test_pileup_axis_label_names_the_unit_of_its_values(quick_run, monkeypatch):
    """The figure's y label is the result's unit, and that unit is per SPAD (the old label said
    'detections per bin per cycle' over values summed over the zone's SPADs)."""
    import sensors.experiment as experiment
    from viz.figures import pyplot

    figures = []
    monkeypatch.setattr(experiment, "_save_figure", lambda fig, path: figures.append(fig) or path)
    res = experiment.pileup_sweep(SENSOR, peak_probabilities=(0.01, 0.9), trials=2)
    assert res["unit"] == "per SPAD per bin per cycle"
    assert res["raw_hist"].max() <= 1.0
    experiment.plot_pileup(res, quick_run[0] / "pileup_label.png")
    ylabel = figures[0].axes[0].get_ylabel()
    pyplot().close(figures[0])  # the real _save_figure closes it; later tests count open figures
    assert res["unit"] in ylabel.replace("\n", " "), ylabel
