"""One build at a time per output folder, and a Ctrl-C that ends in one line.

A build of a one-notebook book whose notebook sleeps holds the lock of its ``_build``
folder: a second build into the same folder is refused with a message naming the running
build (its pid and start time) before it stages anything, and a lock left by a dead process
is taken over. Ctrl-C (SIGINT to the build's process group, as a terminal sends it) ends the
running build with one line on stderr that names the notebook it interrupted and what is kept.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from booktools import build

ROOT = Path(__file__).resolve().parents[1]


def sleepy_repo(tmp_path, seconds=120):
    root = tmp_path / "repo"
    (root / "notebooks").mkdir(parents=True)
    (root / "book").mkdir()
    (root / "_config.yml").write_text("title: t\nexecute:\n  execute_notebooks: 'off'\n")
    (root / "_toc.yml").write_text("format: jb-book\nroot: book/index\nchapters:\n  - file: notebooks/sleepy\n")
    (root / "book" / "index.md").write_text("# Index\n")
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbformat.v4.new_markdown_cell("# sleepy"),
                nbformat.v4.new_code_cell(f"import time\ntime.sleep({seconds})")]
    nbformat.write(nb, root / "notebooks" / "sleepy.ipynb")
    return root


_MAIN = """
import sys
from pathlib import Path
import booktools.build as b
b.repo_root = lambda: Path(sys.argv[1])
sys.exit(b.main(["--out", sys.argv[2], "--no-html"]))
"""


def test_a_second_build_into_one_folder_is_refused_and_ctrl_c_ends_in_one_line(tmp_path):
    root, out = sleepy_repo(tmp_path), tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'book'}:{os.environ.get('PYTHONPATH', '')}"}
    env.pop("PYTHONUNBUFFERED", None)   # as on a bare machine: the progress lines must reach a file as printed
    log = tmp_path / "stdout.txt"
    with log.open("w") as sink:
        first = subprocess.Popen([sys.executable, "-c", _MAIN, str(root), str(out)], stdout=sink,
                                 stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        lock = out / "_build" / build.LOCK_NAME
        deadline = time.monotonic() + 120
        while not lock.is_file():
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "the first build took no lock"
            time.sleep(0.1)
        time.sleep(0.5)   # its record is written right after the file is created
        holder = json.loads(lock.read_text())
        assert holder["pid"] == first.pid
        expected = rf"another build is writing into .*pid {first.pid} on .*started " + re.escape(holder["started"])
        with pytest.raises(build.BuildError, match=expected):
            build.build_book(root=root, out=out, html=False, log=lambda *a: None)
        assert lock.is_file()   # the refused build left the running one's lock alone
        while "executing sleepy" not in log.read_text():
            assert first.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)
        time.sleep(3)   # inside its notebook's sleep
        os.killpg(first.pid, signal.SIGINT)
        _, stderr = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
            first.communicate()   # reaps it and closes its stderr pipe: no ResourceWarning in a later test
    assert first.returncode == 130, (first.returncode, stderr)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "interrupted: the build into" in lines[0] and "while executing sleepy" in lines[0], lines[0]
    assert "kept: 0 stored Monte-Carlo blocks" in lines[0]
    assert not lock.exists()


def test_a_lock_left_by_a_dead_build_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / "_build").mkdir()
    lock = tmp_path / "_build" / build.LOCK_NAME
    lock.write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname(), "started": "then"}))
    root = sleepy_repo(tmp_path / "empty")
    (root / "notebooks" / "sleepy.ipynb").unlink()
    with pytest.raises(build.BuildError, match="no notebooks found"):   # past the lock: the build went on
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)
    assert not lock.exists()


def test_interrupted_line_counts_the_kept_blocks(tmp_path):
    (tmp_path / "montecarlo" / "E1-x").mkdir(parents=True)
    (tmp_path / "montecarlo" / "E1-x" / "replicas_000000_000010.npz").write_bytes(b"")
    assert "kept: 1 stored Monte-Carlo blocks" in build.interrupted_line(tmp_path)
