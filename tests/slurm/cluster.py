"""A private single-node Slurm cluster on loopback, for tests: munged + slurmctld + slurmd.

Everything the daemons write (key, sockets, pid files, state, spool, logs) lives under one folder;
the ports are free ones picked at start, so the cluster touches nothing of the machine's own
Slurm or munge setup. Client commands find it through `SLURM_CONF` (see `env`).
Settings that run in a container without an init system: no systemd, no cgroups, one node of 2 CPUs.
"""

from __future__ import annotations

import getpass
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

DAEMONS = ("slurmctld", "slurmd", "munged")  # started in reverse order, stopped in this order
BINARIES = DAEMONS + ("sbatch", "sinfo", "squeue", "scontrol", "scancel", "srun")
CPUS = 2

SLURM_CONF = """\
ClusterName=riglightning
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
SlurmUser={user}
SlurmdUser={user}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={root}/munge/munge.socket
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool/%n
SlurmctldPidFile={root}/run/slurmctld.pid
SlurmdPidFile={root}/run/slurmd.pid
SlurmctldLogFile={root}/log/slurmctld.log
SlurmdLogFile={root}/log/slurmd.log
PlugStackConfig={root}/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
SwitchType=switch/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SlurmdParameters=config_overrides
ReturnToService=2
KillWait=5
MinJobAge=600
NodeName=localhost NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
"""


def missing_binaries() -> list[str]:
    """The Slurm and munge programs this cluster needs that are not on PATH (or in /usr/sbin)."""
    path = os.environ.get("PATH", "") + os.pathsep + "/usr/sbin"
    return [name for name in BINARIES if shutil.which(name, path=path) is None]


def free_port() -> int:
    """A TCP port on loopback that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LocalSlurmCluster:
    """Start with `start()`, always end with `stop()` (it kills the daemons by their pid files)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.conf = self.root / "slurm.conf"
        # an outer Slurm job's variables (CI inside Slurm) would leak into ours
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
        self.env["SLURM_CONF"] = str(self.conf)
        self.env["PATH"] = self.env.get("PATH", "") + os.pathsep + "/usr/sbin"

    def pid_file(self, daemon: str) -> Path:
        folder = "munge" if daemon == "munged" else "run"
        return self.root / folder / f"{daemon}.pid"

    def run(self, *cmd: str, timeout: float = 30, check: bool = True) -> subprocess.CompletedProcess:
        """A command (`sinfo`, `sbatch`, a daemon, ...) against this cluster; with `check`, a non-zero
        exit raises with its output and the daemons' logs."""
        done = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout, check=False)
        if check and done.returncode != 0:
            raise RuntimeError(
                f"{' '.join(cmd)} exited with {done.returncode}\n{done.stdout}{done.stderr}\n"
                f"{self.log_tails()}"
            )
        return done

    def start(self, timeout: float = 60) -> None:
        """Write the configuration, start the three daemons, wait until the node is idle."""
        for folder in ("munge", "state", "spool", "run", "log"):
            (self.root / folder).mkdir(parents=True, exist_ok=True)
        self.root.chmod(0o700)  # munged refuses key and socket folders that others can write
        key = self.root / "munge" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        (self.root / "plugstack.conf").write_text("")  # keep /etc/slurm/plugstack.conf out
        self.conf.write_text(
            SLURM_CONF.format(
                root=self.root,
                ctld_port=free_port(),
                slurmd_port=free_port(),
                cpus=CPUS,
                user=getpass.getuser(),
            )
        )
        munge = self.root / "munge"
        self.run(
            "munged",
            "--force",
            f"--key-file={key}",
            f"--socket={munge}/munge.socket",
            f"--pid-file={self.pid_file('munged')}",
            f"--log-file={self.root}/log/munged.log",
            f"--seed-file={munge}/munged.seed",
        )
        self.run("slurmctld", "-f", str(self.conf))
        self.run("slurmd", "-f", str(self.conf), "-N", "localhost")
        self.wait_for(
            lambda: self.run("sinfo", "-h", "-o", "%T", check=False).stdout.strip() == "idle",
            timeout,
            "the node to become idle in sinfo",
        )

    def wait_for(self, condition, timeout: float, what: str, poll: float = 0.5) -> None:
        """Poll `condition()` until it is true; on timeout, fail with the daemons' log tails."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}\n{self.log_tails()}")
            time.sleep(poll)

    def log_tails(self, lines: int = 15) -> str:
        """The last lines of each daemon's log, for failure messages."""
        parts = []
        for log in sorted((self.root / "log").glob("*.log")):
            tail = log.read_text(errors="replace").splitlines()[-lines:]
            parts.append(f"--- {log.name}\n" + "\n".join(tail))
        return "\n".join(parts)

    def stop(self, timeout: float = 15) -> None:
        """Cancel the jobs and let them end, SIGTERM each daemon by its pid file (SIGKILL what is left),
        then SIGKILL any process still carrying this cluster's SLURM_CONF (job steps outlive slurmd)."""
        if self.conf.exists():
            try:
                self.run("scancel", "--full", f"--user={getpass.getuser()}", timeout=10, check=False)
                self.wait_for(
                    lambda: not self.run("squeue", "-h", check=False, timeout=10).stdout.strip(),
                    timeout,
                    "the cancelled jobs to end",
                )
            except (subprocess.TimeoutExpired, TimeoutError):
                pass  # the sweep below ends them
        for daemon in DAEMONS:
            pid = self._pid(daemon)
            if pid is None:
                continue
            _signal(pid, signal.SIGTERM)
            deadline = time.monotonic() + timeout
            while _alive(pid) and time.monotonic() < deadline:
                time.sleep(0.2)
            _signal(pid, signal.SIGKILL)
        for pid in _pids_with_env(f"SLURM_CONF={self.conf}"):
            _signal(pid, signal.SIGKILL)

    def _pid(self, daemon: str) -> int | None:
        try:
            return int(self.pid_file(daemon).read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a daemon that exited but was not reaped yet (a zombie) counts as gone
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _signal(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def _pids_with_env(entry: str) -> list[int]:
    """Processes (not this one) whose environment holds `entry` ("NAME=value")."""
    wanted = entry.encode()
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if wanted in (proc / "environ").read_bytes().split(b"\0"):
                found.append(int(proc.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return found
