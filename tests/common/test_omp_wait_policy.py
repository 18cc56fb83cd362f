"""Importing the package asks OpenMP's waiting threads to sleep, not spin (set before
torch loads), and keeps a value the user set."""
from __future__ import annotations

import os
import subprocess
import sys

PROBE = "import os, sumo_dncimm, torch; print(os.environ.get('OMP_WAIT_POLICY'))"


def _run(env_extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env.update(env_extra)
    return subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_the_package_sets_passive_waiting_before_torch_loads():
    assert _run({}) == "PASSIVE"


def test_a_users_own_wait_policy_is_kept():
    assert _run({"OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE"
