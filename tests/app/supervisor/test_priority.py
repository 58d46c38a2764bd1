"""A helper process of the rig's goes behind the loop and does not outlive the rig."""

import os
import subprocess
import sys
import time

HELPER = (
    "import sys, time; from app.supervisor.priority import behind_the_rig; "
    "behind_the_rig(10, int(sys.argv[1])); print(sys.argv[1], flush=True); time.sleep(60)"
)


def test_a_helper_whose_rig_is_gone_already_exits_by_itself():
    """Its parent is not the rig it was started for (that rig died before it got going)."""
    started = time.monotonic()
    gone = subprocess.run(
        [sys.executable, "-c", HELPER, "1"], capture_output=True, text=True, timeout=30
    )
    assert gone.returncode == 0
    assert time.monotonic() - started < 10  # not its 60 s of waiting


def test_a_helper_of_a_living_rig_stays_at_nice_10():
    helper = subprocess.Popen([sys.executable, "-c", HELPER, str(os.getpid())], text=True,
                              stdout=subprocess.PIPE)  # fmt: skip
    try:
        assert helper.stdout.readline().strip() == str(os.getpid())
        time.sleep(1.0)  # two of its checks
        assert helper.poll() is None
        assert os.getpriority(os.PRIO_PROCESS, helper.pid) == 10
        assert os.sched_getscheduler(helper.pid) == os.SCHED_OTHER
    finally:
        helper.kill()
        helper.wait(timeout=10)
