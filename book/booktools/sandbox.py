"""Where a submitted notebook runs: a kernel that sees only its own folder, and outlives nothing.

The grader (:mod:`booktools.grading`) runs each student's notebook in a kernel started by
:class:`SandboxKernelManager`, in one of two modes (:func:`detect_mode`):

``bwrap``
    The kernel runs under bubblewrap (Debian's ``bubblewrap``; ``./run grade`` installs it
    when missing): new mount, PID, network, IPC and UTS namespaces; a filesystem made of the
    read-only system folders (``/usr``), the read-only Python installation, environment and
    book package, a private temporary home and the kernel's own folder (a copy of the
    submission), nothing else; no network; and, when the grader runs as root, the kernel runs
    as the unprivileged user ``nobody`` (uid 65534) with no capabilities. The grader's output
    folder, the references, the key and the other submissions are not in that filesystem.
    When the kernel ends, or is killed, the PID namespace ends with it: every process a cell
    started, detached or not, is killed.
``process``
    The weaker fallback where bubblewrap is missing or cannot create namespaces: the kernel
    runs in its own session and process group, with a minimal environment and a private
    temporary home, in its own folder, as ``nobody`` when the grader runs as root (so the
    grader's private files, mode 0600/0700, cannot be read); as the grader's own user
    otherwise, where it CAN read whatever that user can read. Its processes are killed with
    SIGKILL at the end (the process group, every process that carries the kernel's token, and
    every orphan the kernel left: the grader is their subreaper).

In both, each kernel gets limits: address space (:data:`MEMORY_LIMIT`), processes (when it runs
as ``nobody``: :data:`PROCESS_LIMIT`), and time (:class:`GuardedClient`: a cell that outlives
its time limit is interrupted, and if it ignores the interrupt for :data:`KILL_GRACE` seconds,
a bare ``except:`` for instance, the kernel and every process it started are killed with
SIGKILL; a notebook that outlives its total limit is killed the same way).

What neither mode stops: a notebook can use the CPU and memory it is allowed for as long as
it is allowed, and print anything into its own outputs (its answers are whatever it prints:
the grader compares them with references the notebook never sees).
"""

from __future__ import annotations

import asyncio
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from queue import Empty

from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError
from nbclient.util import ensure_async, run_sync
from traitlets import Any as AnyTrait
from traitlets import Float

from booktools.execution import EnvKernelManager

__all__ = ["MODES", "MEMORY_LIMIT", "PROCESS_LIMIT", "KILL_GRACE", "SANDBOX_UID", "TOKEN_VARIABLE", "Sandbox",
           "detect_mode", "bwrap_command", "SandboxKernelManager", "GuardedClient", "kill_strays"]

MODES = ("bwrap", "process")
"""The isolation modes, strongest first (see the module's docstring)."""

MEMORY_LIMIT = 4 * 2**30
"""Bytes of address space a sandboxed kernel (and each of its processes) may map."""

PROCESS_LIMIT = 256
"""Processes the sandbox user may run at once (enforced when the kernel runs as ``nobody``)."""

KILL_GRACE = 3.0
"""Seconds a cell has to stop once interrupted at its time limit before the kernel is killed."""

SANDBOX_UID = 65534
"""The user (``nobody``) a sandboxed kernel runs as when the grader runs as root."""

TOKEN_VARIABLE = "DDFILTER_SANDBOX_TOKEN"
"""Environment variable holding a kernel's random token (how its stray processes are found)."""

_MODE_ENV = "DDFILTER_SANDBOX"
_TRUSTED_VARIABLE = "DDFILTER_GRADER_MARK"
_TRUSTED_MARK = secrets.token_hex(16)
# the grader's own kernels inherit this process's environment, the sandboxed ones never do; set here,
# not at exec, so it is not in this process's /proc/PID/environ either
os.environ[_TRUSTED_VARIABLE] = _TRUSTED_MARK
_probe_cache = {}


def _bwrap():
    return shutil.which("bwrap")


def _as_root():
    return hasattr(os, "geteuid") and os.geteuid() == 0


def detect_mode(requested=None):
    """``(mode, why)``: the strongest mode that works here, or ``requested`` when it works.

    ``requested`` (or the environment variable ``DDFILTER_SANDBOX``) is ``"bwrap"``,
    ``"process"`` or None (the strongest available). Asking for ``bwrap`` where it cannot run
    is an error; the fallback is only ever chosen openly.

    Raises
    ------
    ValueError
        ``requested`` is not a mode, or ``"bwrap"`` was requested and bubblewrap cannot run.
    """
    requested = requested or os.environ.get(_MODE_ENV) or None
    if requested is not None and requested not in MODES:
        raise ValueError(f"sandbox mode must be one of {MODES} (or unset: the strongest available); got {requested!r}")
    if requested == "process":
        return "process", "requested"
    exe = _bwrap()
    if exe is None:
        why = "bubblewrap (bwrap) is not installed"
    else:
        if exe not in _probe_cache:
            probe = bwrap_command([sys.executable, "-c", "pass"], work=None, home=None, sockets=None)
            try:
                proc = subprocess.run(probe, capture_output=True, text=True, timeout=30)
                _probe_cache[exe] = None if proc.returncode == 0 else (proc.stderr.strip() or f"exit {proc.returncode}")
            except (OSError, subprocess.TimeoutExpired) as exc:
                _probe_cache[exe] = f"{type(exc).__name__}: {exc}"
        why = _probe_cache[exe] and f"bubblewrap cannot create its namespaces here ({_probe_cache[exe][:200]})"
        if not why:
            return "bwrap", f"bubblewrap {exe}"
    if requested == "bwrap":
        raise ValueError(f"sandbox mode 'bwrap' requested but {why}")
    return "process", why


def _package_dirs():
    """The read-only folders the kernel needs: Python, its environment, the book's packages and data."""
    import booktools
    import ddfilter_lite

    dirs = {Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve(), Path(booktools.__file__).resolve().parent,
            Path(ddfilter_lite.__file__).resolve().parent}
    try:
        from ddfilter_lite import thesis_data

        dirs.add(Path(thesis_data.data_dir()).resolve())
    except Exception:   # an installed wheel keeps its data inside the package
        pass
    return sorted(d for d in dirs if d.exists())


_SYSTEM_FILES = ("/etc/ld.so.cache", "/etc/localtime", "/etc/passwd", "/etc/group", "/etc/fonts", "/etc/alternatives",
                 "/etc/hosts", "/etc/nsswitch.conf", "/etc/host.conf")


def bwrap_command(cmd, *, work, home, sockets, as_nobody=None, memory=MEMORY_LIMIT):
    """The bubblewrap command line that runs ``cmd`` in the sandbox (see the module's docstring).

    ``home`` (writable, mounted as ``/home/student``), ``work`` (the kernel's folder, its
    working folder: ``home/work``, so ``/home/student/work``) and ``sockets`` (the kernel's connection folder, writable, at the
    same path inside) may be None (the probe of :func:`detect_mode`). ``as_nobody``
    (default: whether this process is root) drops to uid :data:`SANDBOX_UID` inside.
    """
    as_nobody = _as_root() if as_nobody is None else as_nobody
    args = [_bwrap() or "bwrap", "--die-with-parent", "--new-session", "--unshare-pid", "--unshare-net",
            "--unshare-ipc", "--unshare-uts", "--unshare-cgroup-try"]
    if not _as_root():
        args.append("--unshare-user")
    args += ["--proc", "/proc", "--dev", "/dev", "--tmpfs", "/tmp"]
    for top in ("usr", "bin", "sbin", "lib", "lib64", "lib32", "libx32"):
        host = Path("/") / top
        if host.is_symlink():
            args += ["--symlink", os.readlink(host), str(host)]
        elif host.is_dir():
            args += ["--ro-bind", str(host), str(host)]
    made, bound = {Path("/"), Path("/tmp"), Path("/proc"), Path("/dev")}, [Path("/usr")]

    def mount(kind, source, target):
        target = Path(target)
        if any(target == b or b in target.parents for b in bound):
            return   # already inside a folder the sandbox holds
        for parent in reversed(target.parents):   # made 0755 (bwrap would make them 0700 as root)
            if parent not in made:
                made.add(parent)
                args.extend(["--perms", "0755", "--dir", str(parent)])
        args.extend([kind, str(source), str(target)])
        bound.append(target)

    for path in _SYSTEM_FILES:
        if os.path.exists(path):
            mount("--ro-bind", path, path)
    for folder in _package_dirs():
        mount("--ro-bind", folder, folder)
    if sockets is not None:
        mount("--bind", sockets, sockets)
    if home is not None:
        mount("--bind", home, "/home/student")
    if work is not None:   # inside home (Sandbox.work)
        args += ["--chdir", "/home/student/work"]
    return args + ["--", *_limits(as_nobody, memory), *cmd]


def _nobody_can_run():
    """Whether a kernel dropped to ``nobody`` can start this Python and import the book's package
    (a Python under ``/root``, mode 0700, cannot be run by anyone else); probed once."""
    if "nobody" not in _probe_cache:
        if not (_as_root() and shutil.which("setpriv")):
            _probe_cache["nobody"] = False
        else:
            probe = [*_limits(True, MEMORY_LIMIT), sys.executable, "-c", "import booktools, ddfilter_lite"]
            try:
                ok = subprocess.run(probe, capture_output=True, timeout=60, cwd="/").returncode == 0
            except (OSError, subprocess.TimeoutExpired):
                ok = False
            _probe_cache["nobody"] = ok
    return _probe_cache["nobody"]


def process_as_nobody():
    """Whether a ``process``-mode kernel runs as ``nobody``: the grader is root and ``nobody`` can run Python."""
    return _as_root() and _nobody_can_run()


def _limits(as_nobody, memory):
    """The command prefix that sets the kernel's limits (and drops to ``nobody`` when asked)."""
    prefix = []
    if as_nobody and shutil.which("setpriv"):
        prefix += ["setpriv", f"--reuid={SANDBOX_UID}", f"--regid={SANDBOX_UID}", "--clear-groups",
                   "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--"]
    if shutil.which("prlimit"):
        limits = [f"--as={int(memory)}"]
        if as_nobody:   # a process limit counts every process of the user: only for a user of its own
            limits.append(f"--nproc={PROCESS_LIMIT}")
        prefix += ["prlimit", *limits, "--"]
    return prefix


@dataclass
class Sandbox:
    """One kernel's sandbox: its mode, folders and token; :meth:`kill` ends every process it started.

    Parameters
    ----------
    mode : str
        ``"bwrap"`` or ``"process"`` (:func:`detect_mode`).
    root : path
        A private temporary folder holding ``home/``, ``home/work/`` (the kernel's folder)
        and ``sockets/``; none of it is under the grader's output folder.
    """

    mode: str
    root: Path
    token: str = field(default_factory=lambda: secrets.token_hex(16))
    pgid: int | None = None
    pid: int | None = None
    killed: bool = False
    started: float = field(default_factory=time.time)

    @classmethod
    def create(cls, mode=None):
        """A fresh sandbox in a new temporary folder (remove it with :meth:`cleanup`)."""
        mode, _ = detect_mode(mode)
        root = Path(tempfile.mkdtemp(prefix="ddfilter-sandbox-"))
        for sub in ("home", "home/work", "sockets"):
            (root / sub).mkdir()
        box = cls(mode=mode, root=root)
        if mode == "process":
            _become_subreaper()
        if box.as_nobody:   # the kernel runs as nobody: its own folders are its, the rest stays root's (0700)
            for sub in ("home", "home/work", "sockets"):
                os.chown(root / sub, SANDBOX_UID, SANDBOX_UID)
        return box

    @property
    def as_nobody(self):
        """Whether the kernel runs as uid :data:`SANDBOX_UID` (see the module's docstring)."""
        return _as_root() and (self.mode == "bwrap" or process_as_nobody())

    def describe(self):
        """One line for the grader's report: what this mode isolates, and what it does not."""
        if self.mode == "bwrap":
            return ("bwrap: own filesystem view (system, Python and book package read-only; own folder and home), "
                    "no network, own PID namespace" + (", as nobody" if self.as_nobody else ""))
        who = "as nobody: the grader's private files cannot be read" if self.as_nobody else (
            "as the grader's own user: the notebook CAN read any file that user can read")
        return f"process (weaker, bubblewrap unavailable): own session, minimal environment, private home, {who}"

    @property
    def work(self):
        return self.root / "home" / "work"

    @property
    def home(self):
        return self.root / "home"

    @property
    def sockets(self):
        return self.root / "sockets"

    def environment(self):
        """The kernel's base environment: nothing of the grader's but what a kernel needs (the kernel
        manager adds only the variables the grader names in its ``extra_env``)."""
        home = "/home/student" if self.mode == "bwrap" else str(self.home)
        env = {"PATH": f"{Path(sys.executable).parent}:/usr/local/bin:/usr/bin:/bin", "HOME": home,
               "USER": "student", "LOGNAME": "student", "LANG": "C.UTF-8", "LC_ALL": "C.UTF-8",
               "TMPDIR": "/tmp" if self.mode == "bwrap" else str(self.home),
               "MPLCONFIGDIR": f"{home}/.config/matplotlib", "MPLBACKEND": "agg", "IPYTHONDIR": f"{home}/.ipython",
               "JUPYTER_CONFIG_DIR": f"{home}/.jupyter", "JUPYTER_DATA_DIR": f"{home}/.local/share/jupyter",
               "PYTHONDONTWRITEBYTECODE": "1", "PYDEVD_DISABLE_FILE_VALIDATION": "1",
               "NUMBA_CACHE_DIR": f"{home}/.cache/numba", TOKEN_VARIABLE: self.token}
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_CORETYPE",
                     "NUMBA_DISABLE_JIT"):
            if name in os.environ:
                env[name] = os.environ[name]
        return env

    def seed_caches(self):
        """Copy matplotlib's font list and numba's compiled kernels into the private home.

        Else every kernel builds them anew: the font list takes seconds, and numba, which
        cannot write beside the read-only package, would compile every kernel of the book's
        fits again (minutes for Chapter 6). The kernels come from the grader's own
        ``NUMBA_CACHE_DIR`` (``./run`` points it at the checkout's cache) and from ``__pycache__``
        beside the sources; numba finds the copies under the kernel's ``NUMBA_CACHE_DIR`` by the
        source folder's path, as it names its own cache folders.
        """
        import hashlib

        import ddfilter_lite

        source = os.environ.get("MPLCONFIGDIR")
        if source and Path(source).is_dir():
            target = self.home / ".config" / "matplotlib"
            target.mkdir(parents=True, exist_ok=True)
            for font_list in Path(source).glob("fontlist-*.json"):
                shutil.copy(font_list, target / font_list.name)
        # numba's own cache folder (./run points NUMBA_CACHE_DIR at the checkout's): its subfolders
        # are already named as numba names them, by the source folder's path
        active = os.environ.get("NUMBA_CACHE_DIR")
        if active and Path(active).is_dir():
            for folder in Path(active).iterdir():
                if folder.is_dir():
                    shutil.copytree(folder, self.home / ".cache" / "numba" / folder.name, dirs_exist_ok=True)
        for cache in Path(ddfilter_lite.__file__).resolve().parent.rglob("__pycache__"):
            compiled = [p for p in cache.iterdir() if p.suffix in (".nbi", ".nbc")]
            if not compiled:
                continue
            folder = str(cache.parent)
            target = self.home / ".cache" / "numba" / f"{cache.parent.name}_{hashlib.sha1(folder.encode()).hexdigest()}"
            target.mkdir(parents=True, exist_ok=True)
            for path in compiled:
                shutil.copy2(path, target / path.name)
        if self.as_nobody:
            for folder, _, files in os.walk(self.home):
                os.chown(folder, SANDBOX_UID, SANDBOX_UID)
                for name in files:
                    os.chown(os.path.join(folder, name), SANDBOX_UID, SANDBOX_UID)

    def wrap(self, cmd):
        """The command that starts ``cmd`` (the kernel) in this sandbox."""
        if self.mode == "bwrap":   # the kernel's parent is the namespace's init (pid 1): no parent polling
            return bwrap_command(["env", "-u", "JPY_PARENT_PID", *cmd], work=self.work, home=self.home,
                                 sockets=self.sockets)
        return [*_limits(process_as_nobody(), MEMORY_LIMIT), *cmd]

    def kill(self):
        """SIGKILL the kernel's process group and every stray process of this sandbox (idempotent)."""
        self.killed = True
        with _LIVE_GUARD:
            _LIVE.pop(self.token, None)
            live = [box.pid for box in _LIVE.values() if box.pid is not None]
        if self.pgid is not None:
            try:
                os.killpg(self.pgid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        kill_strays(self.token, live=live, since=self.started if self.mode == "process" else None)

    def cleanup(self):
        """Kill what is left and remove the sandbox's folders."""
        self.kill()
        shutil.rmtree(self.root, ignore_errors=True)


def kill_strays(token, *, live=(), since=None):
    """SIGKILL every process whose environment holds ``token``, and every child of this process
    started at or after ``since`` (a time stamp) outside the trees of the pids ``live`` (the
    kernels still running).

    A cell's detached process (``setsid``, a double fork) leaves the kernel's process group;
    in ``bwrap`` mode the PID namespace ends it anyway, in ``process`` mode this finds it:
    this process is made a child subreaper (Linux), so an orphan of its kernels becomes its
    child instead of init's, and one that cleared its environment is still found. Returns the
    number of processes killed.
    """
    import psutil

    keep = {os.getpid()}
    for pid in live:
        try:
            root = psutil.Process(pid)
            keep |= {root.pid, *(c.pid for c in root.children(recursive=True))}
        except psutil.Error:
            pass
    found = set()
    if since is not None:
        for child in psutil.Process().children():
            try:
                if child.pid in keep or child.create_time() < since - 1.0:
                    continue
                if child.environ().get(_TRUSTED_VARIABLE) == _TRUSTED_MARK:
                    continue   # a kernel of the grader's own (a reference run): it has the grader's environment
                found.add(child)
                found |= set(child.children(recursive=True))
            except psutil.Error:
                pass
    for proc in psutil.process_iter(["pid"]):
        if proc.pid in keep:
            continue
        try:
            if proc.environ().get(TOKEN_VARIABLE) == token:
                found.add(proc)
        except (psutil.Error, OSError):
            pass
    for proc in found:
        try:
            proc.kill()
        except psutil.Error:
            pass
    return len(found)


_LIVE = {}   # token -> Sandbox whose kernel runs
_LIVE_GUARD = threading.Lock()


def _become_subreaper():
    """Make this process the reaper of its orphaned descendants (Linux ``PR_SET_CHILD_SUBREAPER``)."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class SandboxKernelManager(EnvKernelManager):
    """The book's kernel manager, starting its kernel inside a :class:`Sandbox` (``sandbox`` trait).

    The kernel's interrupt is a message on its control channel (a signal cannot reach into
    the PID namespace); its command is wrapped by :meth:`Sandbox.wrap`; its environment is the
    sandbox's (:meth:`Sandbox.environment`), not the grader's, with only the variables the grader
    names in ``extra_env`` (:func:`booktools.execution.kernel_config`) added.
    """

    sandbox = AnyTrait(None, allow_none=True, config=True, help="The Sandbox the kernel runs in.")

    async def _async_launch_kernel(self, kernel_cmd, **kw):
        box = self.sandbox
        if box is None:
            raise RuntimeError("SandboxKernelManager needs a sandbox (config SandboxKernelManager.sandbox)")
        self.kernel_spec.interrupt_mode = "message"
        if box.as_nobody:   # the kernel (nobody) reads its connection file and binds its sockets
            os.chown(self.connection_file, SANDBOX_UID, SANDBOX_UID)
        # the sandbox's own environment, with what the grader adds or removes (extra_env, the grader's own
        # setting, never the student's)
        env = {**box.environment(), **self.extra_env}
        kw["env"] = {k: v for k, v in env.items() if v is not None}
        log = open(box.root / "kernel.log", "ab")   # the kernel's own prints stay off the grader's terminal
        kw["stdout"] = kw["stderr"] = log
        kw["cwd"] = str(box.work) if box.mode == "process" else str(box.root)
        try:
            await super()._async_launch_kernel(box.wrap(kernel_cmd), **kw)
        finally:
            log.close()
        process = getattr(self.provisioner, "process", None)
        if process is not None:
            box.pid = process.pid
            with _LIVE_GUARD:
                _LIVE[box.token] = box
            try:
                box.pgid = os.getpgid(process.pid)
            except OSError:
                box.pgid = None


class GuardedClient(NotebookClient):
    """nbclient's client with time limits a cell cannot hold off.

    At a cell's time limit the kernel is interrupted; a cell still running :attr:`kill_grace`
    seconds later is killed with its whole sandbox (:meth:`Sandbox.kill`), and so is a
    notebook still running :attr:`total_timeout` seconds after its first cell started. The killed cell gets a
    ``TimeoutError`` output; the cells after it are not run (the kernel is gone).
    """

    kill_grace = Float(KILL_GRACE, help="Seconds between the interrupt at a cell's limit and the kill.").tag(config=True)
    total_timeout = Float(None, allow_none=True, help="Seconds the whole notebook may run.").tag(config=True)
    sandbox = AnyTrait(None, allow_none=True)

    def _kill(self):
        if self.sandbox is not None:
            self.sandbox.kill()
        elif self.km is not None and getattr(self.km, "provisioner", None) is not None:
            process = getattr(self.km.provisioner, "process", None)
            if process is not None:
                try:
                    os.killpg(os.getpgid(process.pid), signal.SIGKILL)
                except OSError:
                    process.kill()

    _timer = None

    async def async_execute(self, reset_kc=False, **kwargs):
        try:
            return await super().async_execute(reset_kc=reset_kc, **kwargs)
        finally:
            if self._timer is not None:
                self._timer.cancel()

    async def async_execute_cell(self, cell, cell_index, execution_count=None, store_history=True):
        if self.total_timeout and self._timer is None:   # the clock starts with the first cell, not the kernel
            self._timer = threading.Timer(self.total_timeout, self._total_expired)
            self._timer.daemon = True
            self._timer.start()
        return await super().async_execute_cell(cell, cell_index, execution_count=execution_count,
                                                store_history=store_history)

    execute = run_sync(async_execute)   # nbclient binds its own async_execute at class creation

    def _total_expired(self):
        self.total_expired = True
        self._kill()

    async def _async_poll_for_reply(self, msg_id, cell, timeout, task_poll_output_msg, task_poll_kernel_alive):
        deadline = None if timeout is None else time.monotonic() + timeout
        interrupted = False
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                msg = await ensure_async(self.kc.shell_channel.get_msg(timeout=wait))
            except Empty:
                if not interrupted:
                    interrupted = True
                    try:
                        await ensure_async(self.km.interrupt_kernel())
                    except RuntimeError:   # no kernel left to interrupt
                        pass
                    deadline = time.monotonic() + self.kill_grace
                    continue
                task_poll_kernel_alive.cancel()
                task_poll_output_msg.cancel()
                self._kill()
                cell.setdefault("outputs", []).append(_timeout_output(timeout, killed=True))
                raise DeadKernelError(f"a cell ran longer than {timeout} s and ignored the interrupt: "
                                      f"its kernel and every process it started were killed") from None
            if msg["parent_header"].get("msg_id") != msg_id:
                continue
            try:
                await asyncio.wait_for(task_poll_output_msg, self.iopub_timeout)
            except (TimeoutError, Empty):
                self.log.warning("Timeout waiting for IOPub output")
            task_poll_kernel_alive.cancel()
            return msg


def _timeout_output(timeout, *, killed):
    import nbformat

    how = "ignored the interrupt and was killed" if killed else "was interrupted"
    return nbformat.v4.new_output("error", ename="TimeoutError", evalue=f"the cell ran longer than {timeout} s and {how}",
                                  traceback=[])
