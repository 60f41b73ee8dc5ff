"""A local Zenoh router for the ROS 2 tests (in process, loopback, a free port): what ``rmw_zenohd`` is."""

from __future__ import annotations

import pytest


@pytest.fixture
def ros_router():
    pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
    pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')
    from rmw_listener import router

    from drmpc.run.distributed.launch import free_ports

    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    rt = router(ep)
    yield ep
    rt.close()
