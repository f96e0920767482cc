"""Table 11 through the API by the paper's method: Eq. (30) over 15 block means.

The fake monitor (:mod:`conftest_api`) serves closed-form series of 60 windows, so the 15
instants are the means of 15 blocks of 4 windows and every answer is known exactly: B1's
growing MSB-SE keeps 1; an alternating series (+-1 every window) has equal block means, so 0
where every window gives 1/59; B3's MSB-SE, one step at window 40 (the start of block 10),
gives one rise in 14 differences.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _fake_api import fake_api
from conftest_api import N_WINDOWS
from fastapi.testclient import TestClient

from service.dsp.trend import PAPER_INSTANTS, block_means, monotonicity

M = "paper-spur"
BASE = f"/api/machines/{M}"


@pytest.fixture(scope="module")
def api() -> Iterator[TestClient]:
    with fake_api(M) as client:
        yield client


def test_block_means_are_the_papers_instants() -> None:
    x = [float(k) for k in range(N_WINDOWS)]
    means = block_means(x)
    assert means.size == PAPER_INSTANTS == 15
    assert means.tolist() == [4 * i + 1.5 for i in range(15)]  # blocks of 4: k = 4i..4i+3
    assert block_means([1.0, 2.0, 3.0], 15).tolist() == [1.0, 2.0, 3.0]  # one point per block
    with pytest.raises(ValueError, match="blocks must be >= 1"):
        block_means(x, 0)
    alternating = [(-1.0) ** k for k in range(N_WINDOWS)]
    assert monotonicity(alternating) == pytest.approx(1 / 59)
    assert monotonicity(alternating, instants=15) == 0.0


def test_table_11_default_is_the_papers_method(api: TestClient) -> None:
    d = api.get(f"{BASE}/monotonicity").json()
    assert d["method"] == "sign" and d["instants"] == 15
    rows = {row["bearing"]: row["cells"] for row in d["rows"]}
    assert rows["B1"]["msb_se"] == {"value": 1.0, "n": 60}
    assert rows["B1"]["kurtosis"]["value"] == 0.0  # alternating: equal block means
    assert rows["B2"]["msb_se"]["value"] == 0.0  # alternating
    assert rows["B3"]["msb_se"]["value"] == pytest.approx(1 / 14)  # one step, 14 differences
    assert rows["B4"]["msb_se"]["value"] == 0.0  # constant
    assert rows["B4"]["rms"]["n"] == 59
    # every window, as before
    every = api.get(f"{BASE}/monotonicity", params={"instants": 0}).json()
    assert every["instants"] == 0
    assert every["rows"][0]["cells"]["kurtosis"]["value"] == pytest.approx(1 / 59)


def test_bearing_monotonicity_instants(api: TestClient) -> None:
    url = f"{BASE}/bearings/B3/monotonicity"
    d = api.get(url, params={"indicator": "msb_se", "instants": 15}).json()
    assert d["instants"] == 15 and d["value"] == pytest.approx(1 / 14)
    d = api.get(url, params={"indicator": "msb_se"}).json()
    assert d["instants"] == 0 and d["value"] == pytest.approx(1 / 59)


@pytest.mark.parametrize("instants", ["-1", "100001", "x", "1.5"])
def test_bad_instants_is_422(api: TestClient, instants: str) -> None:
    r = api.get(f"{BASE}/monotonicity", params={"instants": instants})
    assert r.status_code == 422, r.text
    r = api.get(f"{BASE}/bearings/B1/monotonicity", params={"instants": instants})
    assert r.status_code == 422, r.text
