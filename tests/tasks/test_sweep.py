"""`pdjax sweep`: a labelled (xarray, netCDF) and tidy (CSV) grid of linear-route predictions,
each value equal to `pdjax damping`'s for the same design, with its uncertainty; bad input is
one line before any work."""

import json

import numpy as np
import pytest
import xarray as xr
from helpers import read_tidy_csv

from pdjax.app.cli import main


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    assert main(["sweep", "--diameter-mm", "0.5", "--packing", "0.9", "--force-rms", "0.5,2", "--quiet",
                 "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_sweep_writes_a_labelled_dataset_equal_to_damping(swept, capsys):
    """sweep.nc: zeta, zeta_std, frequency_hz over (diameter_mm, packing, force_rms_n, point, mode)
    with the provenance in its attributes; at point 1 and 0.5 N it equals `damping --json` of the
    same design (ζ, its std and f), and the force level changes ζ (the shear is level-dependent)."""
    capsys.readouterr()
    ds = xr.open_dataset(swept / "sweep.nc", engine="scipy")
    assert set(ds.data_vars) == {"zeta", "zeta_std", "frequency_hz"}
    assert ds["zeta"].dims == ("diameter_mm", "packing", "force_rms_n", "point", "mode")
    assert ds.sizes == {"diameter_mm": 1, "packing": 1, "force_rms_n": 2, "point": 3, "mode": 5}
    config = json.loads(ds.attrs["config"])
    assert config["force_rms_n"] == [0.5, 2.0] and len(ds.attrs["config_hash"]) == 16
    assert main(["damping", "--diameter-mm", "0.5", "--packing", "0.9", "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    at = ds.sel(diameter_mm=0.5, packing=0.9, force_rms_n=0.5, point=1)
    np.testing.assert_allclose(at["zeta"].values, [m["zeta"] for m in modes], rtol=1e-9)
    np.testing.assert_allclose(at["zeta_std"].values, [m["zeta_std"] for m in modes], rtol=1e-6)
    np.testing.assert_allclose(at["frequency_hz"].values, [m["frequency_hz"] for m in modes], rtol=1e-9)
    assert np.all(np.isfinite(ds["zeta"].values)) and np.all(ds["zeta_std"].values > 0)
    high = ds["zeta"].sel(force_rms_n=2.0, point=1).values.ravel()
    assert np.max(np.abs(high / at["zeta"].values - 1)) > 0.01


@pytest.mark.slow
def test_sweep_csv_is_the_same_values_tidy(swept):
    """sweep.csv: one row per (diameter, packing, force, point, mode), numbers only, the same
    values as the dataset; the provenance beside it."""
    table = read_tidy_csv(swept / "sweep.csv")
    assert {"diameter_mm", "packing", "force_rms_n", "point", "mode", "zeta", "zeta_std", "frequency_hz"} <= set(table)
    assert len(table["zeta"]) == 2 * 3 * 5
    ds = xr.open_dataset(swept / "sweep.nc", engine="scipy")
    for i in range(len(table["zeta"])):
        at = ds.sel(force_rms_n=table["force_rms_n"][i], point=int(table["point"][i]), mode=int(table["mode"][i]))
        assert float(at["zeta"].squeeze()) == pytest.approx(table["zeta"][i], rel=1e-9)  # 10 digits
    assert json.loads((swept / "provenance.json").read_text())["config"]["packing"] == [0.9]


@pytest.mark.parametrize("argv, needle", [
    (["--diameter-mm", "0.5,abc", "--packing", "0.9"], "--diameter-mm = '0.5,abc' must be comma-separated numbers"),
    (["--diameter-mm", "0.5", "--packing", "0.9,1.5"], "--packing = 1.5 is outside the allowed range"),
    (["--diameter-mm", "3", "--packing", "0.9"], "--diameter-mm = 3 mm is outside the allowed range"),
    (["--diameter-mm", "0.5,0.5", "--packing", "0.9"], "repeats a value"),
    (["--diameter-mm", "0.5", "--packing", "0.9", "--force-rms", "1e6"], "--force-rms = 1000000 N RMS is outside"),
    (["--diameter-mm", "0.5", "--packing", "0.9", "--structure", "disk"], "--structure = 'disk'"),
])
def test_bad_sweep_input_is_one_line_before_any_work(capsys, tmp_path, argv, needle):
    out = tmp_path / "never"
    assert main(["sweep", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_sweep_out_is_checked_before_computing(capsys, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    assert main(["sweep", "--diameter-mm", "0.5", "--packing", "0.9", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a file, not a folder" in err[0]
