"""Shipped paper data and the accuracy metric, checked against the paper's own numbers."""

import pytest

from pdjax import paper
from pdjax.paper.specimens import EMPTY_BEAM_DAMPING, SOLID_BEAM_FREQUENCIES_HZ
from pdjax.bed.material import STAINLESS_STEEL, TUNGSTEN_CARBIDE


def test_withheld_rows_stay_withheld():
    data = paper.load()
    assert all(v is None for v in data["table4"]["experiment"]["0.3"].values())
    assert all(key[0] != 0.3 for key in paper.table4("experiment"))
    assert len(paper.table4("experiment")) == 6 and len(paper.table4("theory")) == 9


def test_paper_model_scores_as_published():
    """The paper's Theory rows against its visible Experiment rows: 0.200 (0.1 mm) and
    0.095 (0.5 mm), as quoted for the paper's model."""
    s = paper.score(paper.table4("theory"))
    assert s["count"] == 30
    assert s["by_diameter"][0.1] == pytest.approx(0.200, abs=5e-4)
    assert s["by_diameter"][0.5] == pytest.approx(0.095, abs=5e-4)


def test_code_constants_match_the_data_file():
    data = paper.load()
    # Section 7.2 and Table 3 as printed (guards the data file against edits)
    assert SOLID_BEAM_FREQUENCIES_HZ == (331.6, 914.1, 1792.0, 2962.3, 4425.2, 6180.7)
    assert EMPTY_BEAM_DAMPING == (0.00298, 0.00250, 0.000571, 0.00112, 0.00113)
    assert data["table3_damping"]["with_particles"] == data["table4"]["experiment"]["0.5"]["100"]
    t2 = data["table2_internal_friction"]
    assert [float(x) for x in TUNGSTEN_CARBIDE.friction_coefficients] == t2["tungsten_carbide"]
    assert [float(x) for x in STAINLESS_STEEL.friction_coefficients] == t2["stainless_steel"]


def test_log_error_rejects_bad_values():
    assert paper.log_error([0.01], [0.001]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="positive"):
        paper.log_error([0.0], [0.01])
    with pytest.raises(ValueError):
        paper.log_error([0.01, 0.02], [0.01])
