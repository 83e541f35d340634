"""config/dds_loopback.xml: a participant under it binds its discovery and data ports on
loopback only, and two processes on this host still talk (docs/hardware_protocol.md, "Who can
reach the ROS side")."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mmam_common.ros.domains import claim_domain_id

pytestmark = pytest.mark.graph

PROFILE = Path(__file__).resolve().parents[1] / "config" / "dds_loopback.xml"

PROBE = textwrap.dedent("""
    import os, sys, time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node(sys.argv[1])
    got = []
    if sys.argv[1] == "talker":
        pub = node.create_publisher(String, "probe", 10)
    else:
        node.create_subscription(String, "probe", lambda m: got.append(m.data), 10)
    end = time.monotonic() + 30
    while time.monotonic() < end and len(got) < 3:
        if sys.argv[1] == "talker":
            pub.publish(String(data="hi"))
        rclpy.spin_once(node, timeout_sec=0.05)
        if sys.argv[1] == "talker" and os.path.exists(sys.argv[2] + ".release"):
            break
    if sys.argv[1] == "listener":
        open(sys.argv[2], "w").close()
    print(len(got), flush=True)
""")


def _udp_binds(pid):
    """The local (address, port) of every UDP socket of process ``pid`` (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    binds = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            address, port = fields[1].split(":")
            octets = bytes.fromhex(address)[::-1]
            binds.append((".".join(str(b) for b in octets), int(port, 16)))
    return binds


@pytest.mark.skipif(not Path("/proc/net/udp").exists(), reason="needs /proc/net/udp")
@pytest.mark.parametrize("profile", [True, False], ids=["loopback_profile", "localhost_range_only"])
def test_the_loopback_profile_binds_the_ports_on_loopback_and_a_local_graph_talks(tmp_path, profile):
    ros_domain, lock = claim_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    done = tmp_path / "done"
    talker = subprocess.Popen([sys.executable, "-c", PROBE, "talker", str(done)], env=env, stdout=subprocess.PIPE,
                              text=True)
    listener = subprocess.Popen([sys.executable, "-c", PROBE, "listener", str(done)], env=env,
                                stdout=subprocess.PIPE, text=True)
    try:
        received = int(listener.communicate(timeout=60)[0].strip() or 0)
        binds = _udp_binds(talker.pid) if talker.poll() is None else []
        Path(str(done) + ".release").touch()
        talker.wait(timeout=10)
    finally:
        talker.kill()
        talker.communicate()
        listener.kill()
        if lock is not None:
            lock.close()
    assert received == 3
    # The participant's well-known unicast ports (7400 + 250 domain + 10 + 2 participant,
    # and + 1) are on loopback only.
    base = 7400 + 250 * ros_domain
    pinned = [b for b in binds if base + 10 <= b[1] < base + 250]
    if profile:
        assert pinned and all(address == "127.0.0.1" for address, _ in pinned), binds
    else:  # the discovery range alone: the same ports wait on every interface
        assert pinned and all(address == "0.0.0.0" for address, _ in pinned), binds
