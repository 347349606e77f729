"""The pluggable stages change no result: trials recorded before them come out again.

The JSON files hold the trials of 8 scenes per domain (pipes, shelf) for CHS and Ŵ_unknown,
recorded by `python -m tests.regression.record_trials` at commit 77dde02, before the execution
record, the localize stage, the predictor protocol and the derived settings existed (the
geometric backend then also made the contact estimate). The settings there let no wall clock
bind, so every column but the times is a function of the code (and, for the path found and
the expansions, of the CPU's float rounding: see the tolerance below). Here the first 2 scenes of each
case are rerun through today's runner (`backend=geometric contact=oracle predictor=none`): a
scene's trial does not depend on the batch it runs in. A full node table was labelled
`plan_timeout` at 77dde02 and is `plan_capacity` now; with a 600 s limit no plan timed out.
"""

import json
import os

import pytest

from tests.regression.record_trials import CASES, compute, path

N_SCENES = 2


def _recorded(domain, planner):
    rows = json.loads(path(domain, planner).read_text())[:N_SCENES]
    for r in rows:
        if r["failure"] == "plan_timeout":
            r["failure"] = "plan_capacity"
    return rows


# Two of the four recorded cases by default, one per domain and planner (each costs ~2 min
# on 2 cores: the solvable-scene filter and the first compiles); BLINDJAX_REGRESSION_ALL=1
# checks all four.
CHECKED = CASES if os.environ.get("BLINDJAX_REGRESSION_ALL") else [("pipes", "chs"), ("shelf", "wunknown")]
assert set(CHECKED) <= set(CASES)


@pytest.mark.slow
@pytest.mark.parametrize("domain, planner", CHECKED)
def test_trials_are_identical_to_those_recorded_before_the_stages_were_pluggable(domain, planner):
    want = _recorded(domain, planner)
    got = compute(domain, planner, N_SCENES)
    assert [r["scene_index"] for r in got] == list(range(N_SCENES))
    for g, w in zip(got, want):
        # The outcome is exact; the path and the work to find it may move a little between
        # CPUs (XLA's float reductions: on one AMD EPYC sandbox 1 of the 16 trials found
        # another path, 2.16 against 2.62 rad, with 1.7 % fewer expansions, the same outcome).
        assert g.pop("path_length") == pytest.approx(w.pop("path_length"), rel=0.25)
        assert g.pop("expansions") == pytest.approx(w.pop("expansions"), rel=0.05)
        # num_marked came after the recording: a surviving mark needs a contact.
        assert "num_marked" not in w
        assert 0 <= g.pop("num_marked") <= g["num_contacts"]
        assert g == w
