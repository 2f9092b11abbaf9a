"""Throw-away servers for the tests: a single-node Slurm and a PostgreSQL, each in a temp folder,
started and stopped by PID, every call under a timeout (a bad Slurm configuration hangs rather
than fails). ``start`` returns None, with the reason in ``why``, where the server cannot run
here (not root, packages missing): the tests that need it skip with that one line."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

SLURM_PACKAGES = ("slurmctld", "slurmd", "munged", "sbatch")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(cmd: list[str], timeout: float = 30, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)


class LocalSlurm:
    """slurmctld and slurmd on this machine with a configuration in ``folder`` (SLURM_CONF)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.conf = self.folder / "slurm.conf"
        self.procs: list[subprocess.Popen] = []
        self.why = ""

    @property
    def env(self) -> dict:
        return {**os.environ, "SLURM_CONF": str(self.conf)}

    def _cannot(self) -> str:
        if os.geteuid() != 0:
            return "not root: slurmd needs root here"
        missing = [p for p in SLURM_PACKAGES if shutil.which(p) is None]
        if missing:
            return f"no {', '.join(missing)} (apt-get install slurm-wlm munge)"
        return ""

    def _munge(self) -> None:
        if run(["pgrep", "-x", "munged"]).returncode == 0:
            return
        Path("/run/munge").mkdir(parents=True, exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        run(["runuser", "-u", "munge", "--", "/usr/sbin/munged"], timeout=20)

    def start(self):
        self.why = self._cannot()
        if self.why:
            return None
        host = socket.gethostname().split(".")[0]
        cpus = os.cpu_count() or 1
        mem_mb = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20 * 0.8)
        for sub in ("state", "spool"):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        f = self.folder
        self.conf.write_text("\n".join([
            "ClusterName=safecrl-test", f"SlurmctldHost={host}", "SlurmUser=root",
            "AuthType=auth/munge", "CredType=cred/munge", "AuthInfo=cred_expire=10",
            "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
            "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "ReturnToService=2",
            "SchedulerType=sched/backfill", "MpiDefault=none", "KillWait=2", "MinJobAge=300",
            "AccountingStorageType=accounting_storage/none", "JobAcctGatherType=jobacct_gather/none",
            "JobCompType=jobcomp/none",
            f"SlurmctldPort={free_port()}", f"SlurmdPort={free_port()}",
            f"StateSaveLocation={f}/state", f"SlurmdSpoolDir={f}/spool",
            f"SlurmctldPidFile={f}/slurmctld.pid", f"SlurmdPidFile={f}/slurmd.pid",
            f"SlurmctldLogFile={f}/slurmctld.log", f"SlurmdLogFile={f}/slurmd.log",
            f"NodeName={host} CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN",
            f"PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP", ""]))
        try:
            self._munge()
            for daemon in ("slurmctld", "slurmd"):
                self.procs.append(subprocess.Popen([f"/usr/sbin/{daemon}", "-D", "-f", str(self.conf)],
                                                   env=self.env, stdout=subprocess.DEVNULL,
                                                   stderr=subprocess.DEVNULL))
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                state = run(["sinfo", "-h", "-o", "%t"], env=self.env, timeout=10).stdout.strip()
                if state.startswith("idle"):
                    return self
                if any(p.poll() is not None for p in self.procs):
                    break
                time.sleep(0.3)
        except (subprocess.TimeoutExpired, OSError) as err:
            self.why = f"Slurm did not start: {err}"
        self.stop()
        self.why = self.why or f"Slurm did not start (see {self.folder}/slurmctld.log, slurmd.log)"
        return None

    def jobs(self) -> list[str]:
        out = run(["squeue", "-h", "-o", "%i %T %j"], env=self.env, timeout=10).stdout
        return [line for line in out.splitlines() if line.strip()]

    def stop(self) -> None:
        if self.procs:
            try:
                run(["scancel", "--full", "-u", "root"], env=self.env, timeout=10)
                deadline = time.monotonic() + 20
                while self.jobs() and time.monotonic() < deadline:
                    time.sleep(0.3)
            except subprocess.TimeoutExpired:
                pass
        for proc in reversed(self.procs):
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        self.procs = []


class LocalPostgres:
    """A PostgreSQL server in ``folder`` on a free local port (initdb, pg_ctl), run as the
    postgres user where the tests run as root (PostgreSQL refuses root)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.data = self.folder / "pgdata"
        self.port = free_port()
        self.why = ""
        self.bin = None

    def _cmd(self, *args: str) -> list[str]:
        if os.geteuid() == 0:
            return ["runuser", "-u", "postgres", "--", *args]
        return list(args)

    def start(self):
        found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
        if not found and shutil.which("initdb") is None:
            self.why = "no PostgreSQL server (apt-get install postgresql)"
            return None
        self.bin = found[-1].parent if found else Path(shutil.which("initdb")).parent
        self.folder.mkdir(parents=True, exist_ok=True)
        if os.geteuid() == 0:
            shutil.chown(self.folder, "postgres", "postgres")
        try:
            init = run(self._cmd(str(self.bin / "initdb"), "-D", str(self.data), "-A", "trust", "-U", "safecrl"),
                       timeout=120)
            if init.returncode:
                self.why = f"initdb failed: {init.stderr.strip()[-200:]}"
                return None
            started = run(self._cmd(str(self.bin / "pg_ctl"), "-D", str(self.data), "-l", str(self.folder / "log"),
                                    "-o", f"-p {self.port} -k {self.folder} -h 127.0.0.1", "-w", "start"),
                          timeout=60)
            if started.returncode:
                self.why = f"pg_ctl start failed: {started.stderr.strip()[-200:]}"
                return None
            made = run(self._cmd(str(self.bin / "createdb"), "-h", "127.0.0.1", "-p", str(self.port),
                                 "-U", "safecrl", "studies"), timeout=30)
            if made.returncode:
                self.why = f"createdb failed: {made.stderr.strip()[-200:]}"
                self.stop()
                return None
        except (subprocess.TimeoutExpired, OSError) as err:
            self.why = f"PostgreSQL did not start: {err}"
            return None
        return self

    @property
    def url(self) -> str:
        return f"postgresql+psycopg://safecrl@127.0.0.1:{self.port}/studies"

    def stop(self) -> None:
        if self.bin is not None and (self.data / "postmaster.pid").exists():
            run(self._cmd(str(self.bin / "pg_ctl"), "-D", str(self.data), "-m", "fast", "-w", "stop"), timeout=60)
