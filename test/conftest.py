"""Test-wide settings: DDS stays on this machine, each pytest run in its own domain."""
import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# One domain per pytest process so parallel runs (and CI beside a developer) never cross-talk.
os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
# Shared memory only, as the graph runs: no sockets at all, and 6 MB images arrive whole. Set
# before any participant exists, since Fast DDS reads its profiles once per process.
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(REPO_ROOT / 'config' / 'fastdds_shm.xml')
SHARED = REPO_ROOT.parent / 'shared'


@pytest.fixture
def shared_data() -> Path:
    """../shared/data, which CI always has; a user's clone may not, so skip with the reason."""
    path = SHARED / 'data'
    if not path.is_dir():
        pytest.skip(f'{path} not present: real benchmark data lives only beside the CI checkout')
    return path


def pytest_sessionfinish(session, exitstatus) -> None:
    """Fault tests SIGKILL nodes on purpose; free the shared memory they could not release."""
    from cyclist_state_ros.graph import remove_stale_shared_memory
    remove_stale_shared_memory()
