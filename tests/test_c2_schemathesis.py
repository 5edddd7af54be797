"""Schemathesis over the whole C2 API, in-process (ASGI), against a live mission.

Every operation gets a few generated requests (valid and invalid ones), checked by every
built-in check: no 5xx, responses and status codes as the schema documents them, bad
input refused, valid input accepted. A request the schema allows may still be refused
for what it means (a plan that cannot fly home, a command that does not fit the
state, an unknown mission): 404, 409 and 422 count as accepted. Bounded: 8 examples per
operation, small size caps on the server. Valid requests with a mission id go to the
live mission; invalid ones keep what was generated.
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path
from typing import Any

import pytest

schemathesis = pytest.importorskip("schemathesis")
pytest.importorskip("fastapi")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.config import SchemathesisConfig  # noqa: E402

from swarmsearch.c2.app import create_app  # noqa: E402
from swarmsearch.c2.settings import Operator, ServerSettings  # noqa: E402

TOKEN = "schemathesis-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
_DB = Path(tempfile.mkdtemp(prefix="c2-schemathesis-")) / "c2.db"
_SETTINGS = ServerSettings(
    max_nodes=40,
    max_uavs=4,
    max_missions=50,
    allowed_hosts=("testserver",),
    operators=(Operator("schemathesis", TOKEN, "operator"),),
    auth_failures=10**6,  # schemathesis tries bad tokens on purpose
)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    APP = create_app(str(_DB), run_engine=False, settings=_SETTINGS)
MID = APP.state.service.create(
    {
        "generator": "grid",
        "rows": 5,
        "cols": 5,
        "width": 500,
        "height": 500,
        "n_uavs": 2,
        "budget_min": 5,
        "budget_max": 6,
        "start": True,
    }
).id
APP.state.service.tick(10.0)
CONFIG = SchemathesisConfig.from_dict(
    {
        "generation": {"max-examples": 8},
        "checks": {"positive_data_acceptance": {"expected-statuses": ["2xx", "404", "409", "422"]}},
    }
)
SCHEMA = schemathesis.openapi.from_asgi("/openapi.json", APP, config=CONFIG)


@SCHEMA.parametrize()
@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case: Any) -> None:
    positive = case.meta is not None and case.meta.generation.mode.is_positive
    if positive and "mid" in (case.path_parameters or {}):
        case.path_parameters["mid"] = MID  # valid requests go to the live mission
    case.call_and_validate(headers=AUTH)
