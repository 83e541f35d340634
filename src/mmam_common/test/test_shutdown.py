"""Bounded shutdown: the handlers, and a real node process stopped in every state."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mmam_common.ros import shutdown
from mmam_common.ros.domains import next_domain_id

ROS2RUN = Path(__file__).resolve().parents[3] / "scripts" / "ros2run"


@pytest.fixture
def restore_handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


def test_the_handler_records_the_first_signal_and_raises_only_when_asked(restore_handlers, monkeypatch):
    forced = []
    monkeypatch.setattr(shutdown, "_force_exit", lambda *args: forced.append(args))
    request = shutdown.install(deadline_s=0.05)
    assert not request.requested
    os.kill(os.getpid(), signal.SIGTERM)
    assert request.requested and request.signum == signal.SIGTERM
    os.kill(os.getpid(), signal.SIGINT)  # a second signal changes nothing
    assert request.signum == signal.SIGTERM
    deadline = time.monotonic() + 5
    while not forced and time.monotonic() < deadline:
        time.sleep(0.01)
    assert forced == [(signal.SIGTERM, 0.05)]  # the deadline guard fired (here: recorded, not exiting)

    request = shutdown.install(raise_interrupt=True, deadline_s=60)
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)  # the handler runs at the next bytecode
    request.raise_interrupt = False


class _Node:
    """A node process whose output is collected by a thread (to wait for a log line)."""

    def __init__(self, executable: str, *ros_args: str) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain_id()))
        self.process = subprocess.Popen([str(ROS2RUN), "mmam_plant_sim", executable, "--ros-args", *ros_args],
                                        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.process.stdout), daemon=True)
        self._reader.start()

    def wait_for(self, text: str, timeout_s: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.process.poll() is None:
            if any(text in line for line in self.lines):
                return True
            time.sleep(0.05)
        return False

    def stop(self, signum: int) -> tuple[float, int, str]:
        started = time.monotonic()
        os.killpg(self.process.pid, signum)
        try:
            self.process.wait(timeout=10)
        finally:
            if self.process.poll() is None:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        seconds = time.monotonic() - started
        self._reader.join(timeout=5)
        return seconds, self.process.returncode, "".join(self.lines)


@pytest.mark.graph
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_spinning_node_exits_cleanly_within_the_bound(signum):
    # The plant waiting in the start-up handshake for nodes that never come: it spins, idle in
    # rcl_wait between its timers, the state in which issue 9 found nodes hung after SIGINT.
    node = _Node("plant", "-p", "wait_for_nodes:=controller")
    assert node.wait_for("plant: mode"), "the plant did not start"
    seconds, code, output = node.stop(signum)
    assert code == 0, output
    assert seconds < 2.0, f"exit took {seconds:.2f} s"
    assert "deadline exceeded" not in output and "Traceback" not in output


@pytest.mark.graph
def test_a_node_stopped_while_starting_exits_at_once():
    # A signal during imports or the constructor ends the process within the bound too.
    node = _Node("plant")
    time.sleep(1.0)
    seconds, code, output = node.stop(signal.SIGINT)
    assert seconds < 2.0, f"exit took {seconds:.2f} s"
    assert code in (0, 1, -signal.SIGINT), output  # 1 / -2: the signal came before main() ran
    assert "deadline exceeded" not in output


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in state  # a zombie is dead (killed, waiting for its reaper)


@pytest.mark.graph
def test_a_forced_exit_runs_its_hooks_so_a_launcher_leaves_no_orphans(tmp_path):
    # A launcher's child runs in a session of its own (as ProcessGraph starts nodes): a
    # forced exit (os._exit) would leave it running, unless the hook kills it first.
    script = tmp_path / "launcher.py"
    script.write_text(
        "import os, signal, subprocess, sys\n"
        "from mmam_common.ros import shutdown\n"
        "child = subprocess.Popen(['sleep', '120'], start_new_session=True)\n"
        "shutdown.on_forced_exit(1, lambda: os.killpg(child.pid, signal.SIGKILL))\n"
        "print(child.pid, flush=True)\n"
        "shutdown._force_exit(signal.SIGTERM, 0.0)\n",
        encoding="utf-8",
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert done.returncode == shutdown.EXIT_FORCED
    assert "shutdown deadline exceeded" in done.stderr
    pid = int(done.stdout.split()[0])
    deadline = time.monotonic() + 10.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid), "the child outlived its launcher's forced exit"
