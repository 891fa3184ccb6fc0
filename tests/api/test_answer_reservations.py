"""The answer budget's reservations: one request alone is admitted, what would exceed the budget is refused
with Retry-After, and every compute answer, sent or failed, releases what it reserved."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api.answers.budget import AnswerBudget
from app.config import Settings
from app.errors import Busy
from app.main import create_app


def test_the_budget_admits_one_request_alone_and_refuses_what_would_exceed_it() -> None:
    budget = AnswerBudget(10_000)
    big = budget.reserve(25_000, "a big batch")  # alone: admitted, however big (its own limit is checked before)
    with pytest.raises(Busy) as refused:
        budget.reserve(1, "one configuration")
    assert "KINSERVE_MAX_PENDING_ANSWER_BYTES" in refused.value.message and refused.value.retry_after == 1
    big.release()
    big.release()  # a second release changes nothing
    assert budget.pending == 0
    first, second = budget.reserve(6_000, "a"), budget.reserve(4_000, "b")  # 10 000: at the limit, admitted
    with pytest.raises(Busy):
        budget.reserve(1, "c")
    first.resize(5_000)  # the exact size, once the body is built
    third = budget.reserve(1_000, "d")
    assert budget.pending == 10_000
    del first  # dropped unreleased: released
    assert budget.pending == 5_000
    second.release()
    third.release()
    assert budget.pending == 0


def test_every_compute_answer_releases_its_reservation(tmp_path: Path) -> None:
    """Answered in one message or in pieces, JSON or .npy, or failed after admission: nothing stays reserved."""
    app = create_app(Settings(data_dir=tmp_path))
    budget: AnswerBudget = app.state.answer_budget
    qs = np.random.default_rng(3).uniform(-1, 1, (3000, 6)).tolist()
    with TestClient(app) as client:
        for body, accept, status in [
            ({"q": qs[0]}, "application/json", 200),
            ({"qs": qs}, "application/json", 200),  # 3.9 MB: sent in pieces
            ({"qs": qs}, "application/x-npy", 200),
            ({"qs": [qs[0], [0, 1.5707963267948966, 0, 0, 0, 0]], "kind": "analytical"}, "application/json", 422),
        ]:  # the last fails while computing (a representation singularity at qs[1]), after admission
            response = client.post("/robots/ur5/jacobian", json=body, headers={"accept": accept})
            assert response.status_code == status, response.text[:300]
            assert status == 200 or "qs[1]" in response.text
            assert budget.pending == 0
        whole = client.post("/robots/ur5/jacobian", json={"qs": qs}).json()["jacobian"]
        assert np.asarray(whole).shape == (3000, 6, 6)
