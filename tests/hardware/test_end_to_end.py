"""The whole loop on the emulator through ur-rtde: `experiments.run backend=rtde` on the shelf
scene of seed 1 detects contacts from the joint signals, localizes them with the particle
filter, retracts, replans and reaches the goal; its signal log replays offline."""

import pathlib
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("rtde_control")

from blindjax.hardware.config import ReplayConfig  # noqa: E402
from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host  # noqa: E402
from blindjax.hardware.replay import replay_log  # noqa: E402
from blindjax.hardware.scene import load_scene  # noqa: E402
from blindjax.hardware.signal_log import read_log  # noqa: E402
from blindjax.robot import ur10e  # noqa: E402

pytestmark = pytest.mark.quiet_cpu  # the emulator runs in real time

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = "emulator_shelf_seed1"


@pytest.mark.slow
def test_a_trial_detects_localizes_retracts_replans_and_reaches_the_goal(tmp_path):
    scene = load_scene(ROOT / "conf" / "scene" / f"{SCENE}.yaml")
    host = free_loopback_host()
    with EmulatorProcess(EmulatorConfig(host=host, q_start=tuple(scene.q_start)),
                         boxes=scene.emulator_boxes()):
        proc = subprocess.run(
            [sys.executable, "-m", "experiments.run", "~experiment", "domain=shelf", "backend=rtde",
             f"robot.host={host}", f"scene={SCENE}", "contact=cpf", "n_scenes=1",
             # the paper's 5 s planning limit ran out on the shared 2-core CPU (plan_timeout)
             "loop.plan_timeout_s=60",
             f"backend.log_dir={tmp_path / 'logs'}", f"hydra.run.dir={tmp_path / 'run'}"],
            cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    trial = pq.read_table(tmp_path / "run" / "trials.parquet").to_pylist()
    assert len(trial) == 1
    trial = trial[0]
    assert trial["backend"] == "rtde" and trial["success"], trial["failure"]
    assert trial["num_contacts"] >= 1 and trial["num_iters"] == trial["num_contacts"] + 1
    assert trial["contact_s"] > 0  # the particle filter ran on every contact

    (log,) = (tmp_path / "logs").glob("trial-*")
    samples, events = read_log(log)
    kinds = [e["kind"] for e in events]
    assert kinds.count("detected") == kinds.count("retracted") == trial["num_contacts"]
    # one call per iteration, after the loop's first move from q_start to its lattice vertex
    assert kinds.count("call") == trial["num_iters"] + 1
    assert kinds[-3:] == ["reached", "missed_samples", "program_stopped"]
    assert np.all(np.isfinite(samples["r"]))
    # offline: the observer re-run on the Parquet log detects on the same calls
    calls = replay_log(log, ur10e(), ReplayConfig(log=str(log)))
    assert [c.contact for c in calls] == [False] + [True] * trial["num_contacts"] + [False]
