"""Test hosts: network namespaces joined by veth links, addressed from 198.18.0.0/15 (RFC 2544's range for
such tests), with a multicast route so DDS discovery can cross them. Needs root and ``ip``."""

import os
import shutil
import signal
import subprocess
from contextlib import contextmanager

from ros_processes import require


def _ip(*arguments: str) -> None:
    subprocess.run(["ip", *arguments], check=True, capture_output=True, text=True)


@contextmanager
def hosts(count: int):
    """``count`` namespaces on one switch (a bridge in a namespace of its own), host i at 198.18.0.(i + 1):
    yields their names; all removed on the way out, whatever happened, with any process still in them."""
    require(os.geteuid() == 0 and shutil.which("ip") is not None,
            "network namespaces need root and the ip command (iproute2)")
    tag = f"uavt{os.getpid() % 100000}"
    switch, names = f"{tag}sw", [f"{tag}h{index}" for index in range(count)]
    try:
        _ip("netns", "add", switch)
        _ip("-n", switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", switch, "link", "set", "br0", "up")
        for index, name in enumerate(names):
            _ip("netns", "add", name)
            _ip("-n", name, "link", "set", "lo", "up")
            _ip("link", "add", "eth0", "netns", name, "type", "veth", "peer", "name", f"port{index}", "netns", switch)
            _ip("-n", switch, "link", "set", f"port{index}", "master", "br0", "up")
            _ip("-n", name, "addr", "add", f"198.18.0.{index + 1}/24", "dev", "eth0")
            _ip("-n", name, "link", "set", "eth0", "up")
            _ip("-n", name, "route", "add", "224.0.0.0/4", "dev", "eth0")     # DDS discovery is multicast
        yield names
    finally:
        for name in (*names, switch):
            if subprocess.run(["ip", "netns", "pids", name], capture_output=True).returncode == 0:
                kill_everything_in(name)
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)


def in_host(host: str) -> list:
    """The prefix that runs a command in ``host`` (``ip netns exec`` execs it: signals reach it directly)."""
    return ["ip", "netns", "exec", host]


def kill_everything_in(host: str) -> None:
    """``kill -9`` every process of the host, as when its computer loses power."""
    listed = subprocess.run(["ip", "netns", "pids", host], capture_output=True, text=True, check=True)
    for pid in map(int, listed.stdout.split()):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
