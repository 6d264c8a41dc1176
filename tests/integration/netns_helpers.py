"""A small private LAN of Linux network namespaces, as a stand-in for several machines (test_ros_netns.py).

Layout of one LAN: a switch namespace holding a bridge, and one namespace per host, each joined to the bridge
by a veth pair. Every veth pair is created inside the switch namespace with its peer end placed straight into
the host namespace (`ip -n SWITCH link add ... peer name eth0 netns HOST`), so no interface ever appears in
the root namespace. The hosts get private addresses in SUBNET on their eth0 and `lo` up, and no route other
than the subnet's: traffic to any other address has nowhere to go.

Names: PREFIX + the creating process's pid + a role ("bearing-as-nt-1234-sim"). The pid tells a namespace of
a live test session from one a crashed run left behind (`stale_namespaces`), which the session fixture in
tests/integration/conftest.py removes.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time

PREFIX = "bearing-as-nt-"
SUBNET = "10.231.7"  # 10.231.7.0/24, inside the namespaces only
SWITCH = "sw"
IP_TIMEOUT_S = 10.0
KILL_GRACE_S = 5.0


class NetnsError(RuntimeError):
    """An `ip` command failed (message: the command and its stderr)."""


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    cmd = ["ip", *args]
    res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=IP_TIMEOUT_S)
    if check and res.returncode != 0:
        raise NetnsError(f"{' '.join(cmd)}: {res.stderr.strip() or f'exit code {res.returncode}'}")
    return res


def unavailable_reason() -> str | None:
    """Why network namespaces cannot be created here (no `ip`, not root, no CAP_NET_ADMIN), or None.
    Tries it: creates and deletes one namespace."""
    if shutil.which("ip") is None:
        return "iproute2 `ip` not found"
    probe = f"{PREFIX}{os.getpid()}-probe"
    res = ip("netns", "add", probe, check=False)
    if res.returncode != 0:
        return (f"cannot create a network namespace (`ip netns add` failed: {res.stderr.strip()}; needs root "
                f"or CAP_NET_ADMIN + CAP_SYS_ADMIN)")
    ip("netns", "del", probe, check=False)
    return None


def namespaces() -> list[str]:
    """Names of this project's network namespaces (any session's)."""
    if shutil.which("ip") is None:
        return []
    res = ip("netns", "list", check=False)
    names = [line.split()[0] for line in res.stdout.splitlines() if line.strip()]
    return sorted(n for n in names if n.startswith(PREFIX))


def owner_pid(name: str) -> int | None:
    rest = name[len(PREFIX):].split("-", 1)[0]
    return int(rest) if rest.isdigit() else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stale_namespaces() -> list[str]:
    """This project's namespaces whose creating process is gone (left behind by a crashed run)."""
    return [n for n in namespaces() if owner_pid(n) is None or not _alive(owner_pid(n))]


def remove_namespace(name: str) -> None:
    """Kill what still runs inside `name` (only processes started into it by its test), then delete it;
    deleting a namespace also destroys the veth ends inside it and so their peers."""
    for sig in (signal.SIGTERM, signal.SIGKILL):  # SIGTERM first: rclpy then frees its shared memory
        pids = _pids_in(name)
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + KILL_GRACE_S
        while pids and _pids_in(name) and time.monotonic() < end:
            time.sleep(0.05)
    ip("netns", "del", name, check=False)


def _pids_in(name: str) -> list[int]:
    return [int(p) for p in ip("netns", "pids", name, check=False).stdout.split() if p.isdigit()]


def root_veths() -> set[str]:
    """veth interfaces of the root namespace (none of the LAN's may ever be among them)."""
    res = ip("-j", "link", "show", "type", "veth", check=False)
    return {link["ifname"] for link in json.loads(res.stdout or "[]")}


class Lan:
    """Hosts on one bridge. `Lan(["sim", "a", "b"])` creates the namespaces; `close()` removes them."""

    def __init__(self, hosts: list[str]):
        self.tag = f"{PREFIX}{os.getpid()}-"
        self.hosts = list(hosts)
        self.created: list[str] = []
        self.address = {h: f"{SUBNET}.{k + 1}" for k, h in enumerate(self.hosts)}
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def ns(self, host: str) -> str:
        return self.tag + host

    def _add(self, name: str) -> None:
        ip("netns", "add", name)
        self.created.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def _build(self) -> None:
        sw = self.ns(SWITCH)
        self._add(sw)
        ip("-n", sw, "link", "add", "br0", "type", "bridge")
        ip("-n", sw, "link", "set", "br0", "up")
        for host in self.hosts:
            ns = self.ns(host)
            self._add(ns)
            port = f"p-{host}"[:15]
            ip("-n", sw, "link", "add", port, "type", "veth", "peer", "name", "eth0", "netns", ns)
            ip("-n", sw, "link", "set", port, "master", "br0")
            ip("-n", sw, "link", "set", port, "up")
            ip("-n", ns, "addr", "add", f"{self.address[host]}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")
        self._wait_reachable()

    def _wait_reachable(self, timeout: float = 10.0) -> None:
        """Until every host's eth0 is up with its address (the bridge ports take a moment to forward)."""
        end = time.monotonic() + timeout
        for host in self.hosts:
            while True:
                res = ip("-n", self.ns(host), "-j", "addr", "show", "dev", "eth0", check=False)
                info = json.loads(res.stdout or "[]")
                ready = info and info[0].get("operstate") == "UP" and any(
                    a.get("local") == self.address[host] and "tentative" not in a for a in info[0].get("addr_info", []))
                if ready:
                    break
                if time.monotonic() > end:
                    raise NetnsError(f"eth0 of {self.ns(host)} not up with {self.address[host]} after {timeout:g} s")
                time.sleep(0.05)

    def exec_prefix(self, host: str) -> list[str]:
        return ["ip", "netns", "exec", self.ns(host)]

    def peers_of(self, host: str) -> str:
        """ROS_STATIC_PEERS of `host`: the other hosts' addresses."""
        return ";".join(self.address[h] for h in self.hosts if h != host)

    def counters(self, host: str) -> dict:
        """Packet and byte counters of `host`'s eth0 (its end of the veth pair)."""
        res = ip("-n", self.ns(host), "-j", "-s", "link", "show", "dev", "eth0")
        stats = json.loads(res.stdout)[0]["stats64"]
        return {"rx_packets": stats["rx"]["packets"], "tx_packets": stats["tx"]["packets"],
                "rx_bytes": stats["rx"]["bytes"], "tx_bytes": stats["tx"]["bytes"]}

    def routes(self, host: str) -> list[str]:
        res = ip("-n", self.ns(host), "-4", "route", "show", check=False)
        return [line.strip() for line in res.stdout.splitlines() if line.strip()]

    def close(self) -> list[str]:
        """Remove every namespace of this LAN; returns the names that are still there afterwards."""
        for name in reversed(self.created):
            remove_namespace(name)
        left = [n for n in namespaces() if n.startswith(self.tag)]
        self.created = []
        return left
