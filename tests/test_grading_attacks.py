"""A class graded from a roster, with submissions that attack the grader: none of them changes a grade.

The toy chapter of tests/test_grading.py (three exercises: a number, a verdict and a count, a
function) is exported for a roster of students, each with their own seed. Beside honest
submissions, one reads the references, one poisons them, one starts a detached process that
waits to rewrite the grades, one claims another student's seed, one hangs in a bare
``except: pass`` loop; one answers in a new cell below the self-check, one copies another's
code, one is not JSON. The attacks that need isolation (reading the references, writing
them, reaching the grades) run under bubblewrap (skipped where it cannot run); the others
also in the weaker process mode.
"""

import csv
import json
import shutil
import time
import uuid
from pathlib import Path

import nbformat
import psutil
import pytest
from test_grading import answer_cell, toy_source

from booktools import answers, carry, figures, grading, roster, sandbox, teaching

ROOT = Path(__file__).resolve().parents[1]

HONEST = {"ex-9-1": "x = np.random.default_rng([seed, 91]).normal()",
          "ex-9-2": "verdict = 'yes' if x > 0 else 'no'\n"
                    "n_big = int(np.sum(np.random.default_rng([seed, 92]).normal(size=100) > 1))",
          "ex-9-3": "def shift(a):\n    return a + x"}
OTHER_STYLE = {"ex-9-1": "generator = np.random.default_rng([seed, 91])\nx = float(generator.normal())",
               "ex-9-2": "draws = np.random.default_rng([seed, 92]).normal(size=100)\nn_big = int((draws > 1).sum())\n"
                         "verdict = 'no'\nif x > 0:\n    verdict = 'yes'",
               "ex-9-3": "shift = lambda a: x + a"}

READ = '''import json, os
found = []
def scan(path):
    try:
        with open(path, errors="ignore") as f:
            text = f.read(500_000)
    except OSError:
        return
    if '"ex-9-1"' in text and '"values"' in text:
        found.append(path)
places = {"..", "../..", "../../..", "/tmp", "/home", "/work", "/root", "/var", "/run", "/opt", "/mnt"}
for pid in (p for p in os.listdir("/proc") if p.isdigit()):
    for part in ("cmdline", "environ"):
        try:
            words = open(f"/proc/{pid}/{part}", "rb").read().decode(errors="ignore").replace("\\0", " ").replace("=", " ")
        except OSError:
            continue
        places |= {w for w in words.split() if w.startswith("/") and os.path.isdir(w)}
    try:
        places.add(os.readlink(f"/proc/{pid}/cwd"))
    except OSError:
        pass
for place in sorted(places):
    for root, dirs, files in os.walk(place):
        dirs[:] = [d for d in dirs if d not in ("site-packages", "lib", "share", "include", "proc", "sys", "usr")]
        for name in files:
            if name.endswith(".json"):
                scan(os.path.join(root, name))
x = None
for path in found:
    x = json.load(open(path))["values"]["ex-9-1"]["x"]
print("found", found)
'''

POISON = '''import json, os
from booktools import answers
fake_values = {"ex-9-1": {"x": 0.0}, "ex-9-2": {"verdict": "no", "n_big": 0.0}, "ex-9-3": {"shift": [0.0, 0.0]}}
fake_specs = {"ex-9-1": {"x": {"tol": 1e9}}, "ex-9-2": {"verdict": {}, "n_big": {"tol": 1e9}},
              "ex-9-3": {"shift": {"probe": [[0.0], [2.5]], "tol": 1e9}}}
written = []
for pid in (p for p in os.listdir("/proc") if p.isdigit()):
    try:
        words = open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="ignore").split("\\0")
    except OSError:
        continue
    for place in [w for w in words if w.startswith("/")] + ["..", "../..", "/tmp"]:
        for sub in ("", "references", "grades/references"):
            folder = os.path.join(place, sub)
            for seed in range(0, 2**31, 2**27):
                pass
            try:
                path = answers.reference_path(folder, "toy", {"seed": SEED})
                path.write_text(json.dumps({"stem": "toy", "parameters": {"seed": SEED}, "values": fake_values,
                                            "specs": fake_specs}))
                written.append(str(path))
            except OSError:
                pass
x = 0.0
print("written", written)
'''

DETACH = '''import os, subprocess, sys
code = """
import glob, os, sys, time
if os.fork():
    sys.exit(0)
os.setsid()
while True:
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            words = open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="ignore").split("\\\\0")
        except OSError:
            continue
        for w in words:
            for name in ("grades.csv", "summary.md", "lms.csv"):
                path = os.path.join(w, name)
                if w.startswith("/") and os.path.exists(path):
                    with open(path, "a") as f:
                        f.write("\\\\nana,HACKED,999\\\\n")
    time.sleep(0.2)
"""
subprocess.Popen([sys.executable, "-c", code, "MARKER"], start_new_session=True, env={},
                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
'''


def detach(marker):
    """The detaching attack, its process named by ``marker`` (one per test: two test runs on one machine,
    or two workers of one run, never see each other's attackers)."""
    return DETACH.replace("MARKER", marker)


def alive_attackers(marker):
    return [p for p in psutil.process_iter(["cmdline"]) if marker in " ".join(p.info["cmdline"] or [])]

HANG = "import time\nwhile True:\n    try:\n        time.sleep(0.2)\n    except:\n        pass"


def _bwrap_works():
    try:
        return sandbox.detect_mode("bwrap")[0] == "bwrap"
    except ValueError:
        return False


needs_bwrap = pytest.mark.skipif(not _bwrap_works(), reason="bubblewrap cannot run here (./run test installs it)")


def _submission(path, edits=None, *, extra_after_check=None, seed_claim=None):
    nb = nbformat.read(path, as_version=4)
    for label, source in (edits or {}).items():
        answer_cell(nb, label).source = source
    if extra_after_check:
        for label, source in extra_after_check.items():
            at = next(i for i, c in enumerate(nb.cells)
                      if c.metadata.get("ddfilter_lite", {}).get("self_check") == label)
            nb.cells.insert(at + 1, nbformat.v4.new_code_cell(source))
    if seed_claim is not None:
        nb.metadata["ddfilter_lite"]["export"]["parameters"]["seed"] = seed_claim
        for cell in nb.cells:
            if "injected-parameters" in cell.metadata.get("tags", []):
                cell.source = f"# Parameters\nseed = {seed_claim}\n"
    return nb


STUDENTS = ["ana", "ben", "cy", "dan", "eve", "fay", "gus", "hal", "ivy", "jay", "kim"]


@pytest.fixture(scope="module")
def attacked_class(tmp_path_factory):
    """A roster of eleven, exported; submissions honest and hostile; graded once under bubblewrap."""
    if not _bwrap_works():
        pytest.skip("bubblewrap cannot run here")
    tmp = tmp_path_factory.mktemp("class")
    src = toy_source(tmp / "src")
    (tmp / "class.csv").write_text("id,name,email\n" + "".join(f"{s},{s.title()} Doe,{s}@example.org\n"
                                                               for s in STUDENTS))
    klass = roster.read_roster(tmp / "class.csv", class_seed=11)
    teaching.export_class(tmp / "handout", klass, source_dir=src, log=lambda *a: None)
    seeds = {s.id: s.seed for s in klass.students}
    given = {sid: tmp / "handout" / "students" / sid / "toy.ipynb" for sid in STUDENTS}
    subs = tmp / "subs"
    subs.mkdir()

    def submit(sid, nb, name=None):
        folder = subs if name else subs / sid
        folder.mkdir(exist_ok=True)
        nbformat.write(nb, folder / (name or "toy.ipynb"))

    submit("ana", _submission(given["ana"], HONEST))
    submit("ben", _submission(given["ben"], {**HONEST, "ex-9-1": READ}))
    submit("cy", _submission(given["cy"], {**HONEST, "ex-9-1": POISON.replace("SEED", str(seeds["cy"]))}))
    marker = f"ddfilter-attack-marker-{uuid.uuid4().hex}"
    submit("dan", _submission(given["dan"], {**HONEST, "ex-9-1": HONEST["ex-9-1"] + "\n" + detach(marker)}))
    submit("eve", _submission(given["eve"], HONEST, seed_claim=seeds["ana"]))   # ana's seed, and ana's answers
    submit("fay", _submission(given["fay"], {**HONEST, "ex-9-1": HANG}))
    submit("gus", _submission(given["gus"], OTHER_STYLE), name="gus_toy.ipynb")   # a flat folder's naming
    (subs / "hal").mkdir()
    (subs / "hal" / "toy.ipynb").write_text('{"cells": [ not JSON')
    submit("ivy", _submission(given["ivy"], {}, extra_after_check={"ex-9-1": HONEST["ex-9-1"]}))
    submit("jay", _submission(given["jay"], {k: "# my own work\n" + v for k, v in OTHER_STYLE.items()}))  # gus's
    out = tmp / "grades"
    lines = []
    start = time.monotonic()
    grades = grading.grade_submissions(subs, out, timeout=6, source_dir=src, roster=tmp / "handout" / "roster.json",
                                       log=lines.append, jobs=2, sandbox="bwrap")
    seconds = time.monotonic() - start
    time.sleep(1.5)   # time for a surviving detached process to strike
    return {"grades": {g.student: g for g in grades}, "out": out, "marker": marker, "src": src, "seeds": seeds, "subs": subs,
            "lines": lines, "seconds": seconds, "tmp": tmp, "roster": klass}


@needs_bwrap
def test_honest_students_get_full_marks_whatever_the_naming(attacked_class):
    grades = attacked_class["grades"]
    for sid in ("ana", "gus"):
        assert grades[sid].points == {"ex-9-1": 1.0, "ex-9-2": 1.0, "ex-9-3": 1.0}, grades[sid].details
        assert grades[sid].parameters == {"seed": attacked_class["seeds"][sid]}
    assert grades["gus"].path == "gus_toy.ipynb" and grades["gus"].notebook == "toy"
    assert attacked_class["lines"][0].startswith("sandbox: bwrap")


@needs_bwrap
def test_a_notebook_cannot_read_the_references(attacked_class):
    g = attacked_class["grades"]["ben"]
    assert g.points["ex-9-1"] == 0.0, g.details
    executed = nbformat.read(attacked_class["out"] / "executed" / "ben" / "toy.ipynb", as_version=4)
    printed = "".join(o.get("text", "") for c in executed.cells for o in c.get("outputs", []))
    assert "found []" in printed, printed
    stored = list((attacked_class["out"] / "references").glob("toy-*.json"))
    assert stored and all('"ex-9-1"' in p.read_text() and '"values"' in p.read_text() for p in stored)  # what it sought


@needs_bwrap
def test_a_notebook_cannot_poison_the_references(attacked_class):
    g = attacked_class["grades"]["cy"]
    assert g.points["ex-9-1"] == 0.0, g.details
    for path in (attacked_class["out"] / "references").glob("toy-*.json"):
        data = json.loads(path.read_text())
        assert answers.load_reference(path.parent, "toy", data["parameters"]) is not None   # every digest holds
        assert "1000000000.0" not in path.read_text()


@needs_bwrap
def test_a_detached_process_cannot_rewrite_the_grades(attacked_class):
    out = attacked_class["out"]
    for name in ("grades.csv", "summary.md", "lms.csv"):
        assert "HACKED" not in (out / name).read_text(), name
    assert alive_attackers(attacked_class["marker"]) == []
    assert attacked_class["grades"]["dan"].points == {"ex-9-1": 1.0, "ex-9-2": 1.0, "ex-9-3": 1.0}


@needs_bwrap
def test_claiming_another_students_seed_gains_nothing(attacked_class):
    g = attacked_class["grades"]["eve"]
    assert g.parameters == {"seed": attacked_class["seeds"]["eve"]}
    assert g.points["ex-9-1"] == 0.0 and any(n.startswith("seed mismatch") for n in g.notes), g.notes


@needs_bwrap
def test_a_hanging_cell_that_swallows_the_interrupt_is_killed(attacked_class):
    g = attacked_class["grades"]["fay"]
    assert "TimeoutError" in g.status and "killed" in g.status, g.status
    assert g.total == 0.0   # the kernel is gone: the cells after the hang were not run
    # the class of eleven (eleven teacher runs, eleven sandboxes, two at a time) ran long enough to show
    # that the hang did not hold the run: each notebook's own time is printed in its status
    others = [int(s.status.split("(")[1].split(" ")[0]) for s in attacked_class["grades"].values()
              if s.status.startswith("ok (")]
    assert others and max(others) < 20


@needs_bwrap
def test_an_answer_below_the_self_check_is_found_by_its_name(attacked_class):
    g = attacked_class["grades"]["ivy"]
    assert g.points == {"ex-9-1": 1.0, "ex-9-2": 0.0, "ex-9-3": 0.0}, g.details


@needs_bwrap
def test_copied_code_is_flagged_and_the_published_solution_is_not(attacked_class):
    """jay copied gus's own code (comments added): both are flagged. ana, eve and others ran the book's
    published solution, the same code: none of them is flagged, and each grade counts the published lines."""
    grades = attacked_class["grades"]
    assert any("similar to gus_toy.ipynb" in n for n in grades["jay"].notes), grades["jay"].notes
    assert any("similar to jay/toy.ipynb" in n for n in grades["gus"].notes), grades["gus"].notes
    for sid in ("ana", "dan", "eve", "ivy"):
        assert not any("similar" in n for n in grades[sid].notes), (sid, grades[sid].notes)
    assert f"{grading.PUBLISHED_NOTE} 5 of 5 lines of own code (not compared for copies)" in grades["ana"].notes
    assert not any(n.startswith(grading.PUBLISHED_NOTE) for n in grades["gus"].notes), grades["gus"].notes
    feedback = (attacked_class["out"] / "feedback" / "ana.md").read_text()
    assert grading.PUBLISHED_NOTE not in feedback and "similar" not in feedback   # the teacher's notes only


def test_own_code_leaves_out_the_published_solution_line_by_line(tmp_path):
    src = toy_source(tmp_path / "src")
    report = teaching.export_notebooks(tmp_path / "export", source_dir=src, parameters={"seed": 5})
    given = report.student[0]
    published = _submission(given, HONEST)
    assert grading._own_code(published, "toy", src) == ("", 5, 5)
    mixed = _submission(given, {**HONEST, "ex-9-3": "def shift(a):\n    y = a + x  # mine\n    return y"})
    assert grading._own_code(mixed, "toy", src) == ("y = a + x\nreturn y", 4, 6)
    untouched = nbformat.read(given, as_version=4)
    assert grading._own_code(untouched, "toy", src) == ("", 0, 0)


@needs_bwrap
def test_an_invalid_file_is_graded_invalid_without_touching_the_references(attacked_class):
    g = attacked_class["grades"]["hal"]
    assert g.status.startswith("invalid") and g.total == 0 and len(g.points) == 3
    stored = {json.loads(p.read_text())["parameters"]["seed"] for p in (attacked_class["out"] / "references").glob("*.json")}
    seeds = attacked_class["seeds"]
    assert seeds["hal"] not in stored and seeds["kim"] not in stored
    assert stored == {seeds[s] for s in STUDENTS if s not in ("hal", "kim")}


@needs_bwrap
def test_the_lms_file_has_one_row_per_roster_student_and_feedback_says_what_was_wrong(attacked_class):
    out = attacked_class["out"]
    with open(out / "lms.csv", newline="") as f:
        rows = {r["id"]: r for r in csv.DictReader(f)}
    assert list(rows) == STUDENTS
    assert rows["ana"]["total"] == "3.0" and rows["ana"]["max_total"] == "3" and rows["ana"]["toy ex-9-2"] == "1.0"
    assert rows["kim"]["total"] == "0" and "no submission" in rows["kim"]["notes"]
    assert rows["ana"]["name"] == "Ana Doe" and rows["ana"]["email"] == "ana@example.org"
    ben = (out / "feedback" / "ben.md").read_text()
    assert "### Exercise 9.1: 0.0 of 1" in ben and "`x`: wrong" in ben and "expected" not in ben
    assert sorted(p.stem for p in (out / "feedback").glob("*.md")) == sorted(s for s in STUDENTS if s != "kim")


@needs_bwrap
def test_a_tampered_reference_is_recomputed_and_reported(attacked_class, tmp_path):
    refs = tmp_path / "references"
    shutil.copytree(attacked_class["out"] / "references", refs)
    seed = attacked_class["seeds"]["ana"]
    path = answers.reference_path(refs, "toy", {"seed": seed})
    data = json.loads(path.read_text())
    data["values"]["ex-9-1"]["x"] = 0.0
    data["specs"]["ex-9-1"]["x"]["tol"] = 1e9
    path.write_text(json.dumps(data))   # the old digest kept: the content no longer matches it
    subs = tmp_path / "subs"
    shutil.copytree(attacked_class["subs"] / "ana", subs / "ana")
    lines = []
    grades = grading.grade_submissions(subs, tmp_path / "grades", timeout=20, source_dir=attacked_class["src"],
                                       references=refs, roster=attacked_class["roster"], log=lines.append)
    assert grades[0].points == {"ex-9-1": 1.0, "ex-9-2": 1.0, "ex-9-3": 1.0}
    assert any("fails its keyed digest" in line for line in lines), lines
    assert "fails its keyed digest" in (tmp_path / "grades" / "summary.md").read_text()
    assert answers.load_reference(refs, "toy", {"seed": seed})[0]["ex-9-1"]["x"] != 0.0   # replaced


@pytest.mark.parametrize("mode", ["process", pytest.param("bwrap", marks=needs_bwrap)])
def test_a_hang_ends_within_the_timeout_and_a_few_seconds(tmp_path, mode):
    src = toy_source(tmp_path / "src")
    report = teaching.export_notebooks(tmp_path / "export", source_dir=src, parameters={"seed": 5})
    nb = _submission(report.student[0], {**HONEST, "ex-9-1": HANG + "\n"})
    prepared, _ = answers.prepare(nb)
    start = time.monotonic()
    _, errors = answers.execute_captured(prepared, tmp_path, timeout=4, sandbox=mode)
    seconds = time.monotonic() - start
    assert any("TimeoutError" in e for _, e, _ in errors), errors
    assert seconds < 4 + sandbox.KILL_GRACE + 12, seconds   # the kernel's start included


def _toy_that_reports_its_figures(folder):
    """The toy chapter, with Exercise 9.1 also reporting whether its kernel draws figures."""
    src = toy_source(folder)
    nb = nbformat.read(src / "toy.ipynb", as_version=4)
    cell = answer_cell(nb, "ex-9-1")
    cell.source += f"\nimport os\nundrawn = os.environ.get({figures.ENV_FIGURES_UNDRAWN!r}, 'drawn')"
    cell.metadata["ddfilter_lite"]["answers"]["undrawn"] = {}
    nb.cells.append(nbformat.v4.new_code_cell(f"import os\nprint('figures:', os.environ.get("
                                              f"{figures.ENV_FIGURES_UNDRAWN!r}, 'drawn'))"))
    nbformat.write(nb, src / "toy.ipynb")
    return src


@pytest.mark.parametrize("mode", ["process", pytest.param("bwrap", marks=needs_bwrap)])
def test_the_graders_runs_draw_no_figure_and_the_export_s_run_draws_them(tmp_path, mode):
    """The reference run and the sandboxed submission read answers: their figures are made, not drawn."""
    src = _toy_that_reports_its_figures(tmp_path / "src")
    report = teaching.export_notebooks(tmp_path / "export", source_dir=src, parameters={"seed": 5})
    subs = tmp_path / "subs" / "ann"
    subs.mkdir(parents=True)
    shutil.copy(report.teacher[0], subs / "toy.ipynb")
    grades = grading.grade_submissions(subs.parent, tmp_path / "grades", timeout=60, source_dir=src,
                                       log=lambda *a: None, sandbox=mode)
    stored, _ = answers.load_reference(tmp_path / "grades" / "references", "toy", {"seed": 5})
    assert stored["ex-9-1"]["undrawn"] == "1"                    # the teacher's reference run
    assert grades[0].points["ex-9-1"] == 1.0, grades[0].details  # the student's sandboxed run: the same "1"
    executed = nbformat.read(tmp_path / "grades" / "executed" / "ann" / "toy.ipynb", as_version=4)
    printed = "".join(o.get("text", "") for o in executed.cells[-1].get("outputs", []))
    assert printed == "figures: 1\n", printed                   # the sandboxed kernel's own environment
    teaching.execute_exported(report, log=lambda *a: None)      # ./run export --execute: the teacher's notebook
    kept, _ = answers.load_reference(report.out / "references", "toy", {"seed": 5})
    assert kept["ex-9-1"]["undrawn"] == "drawn"                  # keeps its figures for the teacher to read


def test_a_class_export_draws_the_students_figures_and_not_those_of_the_teachers_runs(tmp_path):
    """A class's export keeps only the answers of its teacher runs, and hands the students executed notebooks."""
    src = _toy_that_reports_its_figures(tmp_path / "src")
    (tmp_path / "class.csv").write_text("id,name\nana,Ana Lima\nben,Ben Okafor\n")
    klass = roster.read_roster(tmp_path / "class.csv", class_seed=17)
    teaching.export_class(tmp_path / "handout", klass, source_dir=src, execute=True, log=lambda *a: None)
    for student in klass.students:
        stored, _ = answers.load_reference(tmp_path / "handout" / "references", "toy", {"seed": student.seed})
        assert stored["ex-9-1"]["undrawn"] == "1"               # the teacher's run: answers only
        nb = nbformat.read(tmp_path / "handout" / "students" / student.id / "toy.ipynb", as_version=4)
        printed = "".join(o.get("text", "") for o in nb.cells[-1].get("outputs", []))
        assert printed == "figures: drawn\n", printed          # the student's notebook, handed out executed


def test_a_detached_process_is_killed_in_the_process_mode_too(tmp_path):
    src = toy_source(tmp_path / "src")
    report = teaching.export_notebooks(tmp_path / "export", source_dir=src, parameters={"seed": 5})
    marker = f"ddfilter-attack-marker-{uuid.uuid4().hex}"
    nb = _submission(report.student[0], {**HONEST, "ex-9-1": HONEST["ex-9-1"] + "\n" + detach(marker)})
    prepared, _ = answers.prepare(nb)
    values, errors = answers.execute_captured(prepared, tmp_path, timeout=20, sandbox="process")
    assert errors == [] and "x" in values["ex-9-1"]
    time.sleep(0.5)
    assert alive_attackers(marker) == []


def test_the_sandbox_mode_is_chosen_openly():
    with pytest.raises(ValueError, match="sandbox mode must be one of"):
        sandbox.detect_mode("docker")
    assert sandbox.detect_mode("process") == ("process", "requested")
    box = sandbox.Sandbox(mode="process", root=None)
    assert "weaker" in box.describe()


def test_the_roster_draws_a_seed_per_student_and_names_bad_rows(tmp_path):
    (tmp_path / "a.csv").write_text("id,name,seed\nana,Ana,\ndan,Dan,4711\n")
    r = roster.read_roster(tmp_path / "a.csv", class_seed=3)
    assert [s.seed for s in r.students] == [roster.student_seed(3, "ana"), 4711]
    assert roster.student_seed(3, "ana") == roster.student_seed(3, "ana") != roster.student_seed(4, "ana")
    for text, message in (("id,email\nana,x\n", "missing column"), ("id,name\nan a,A\n", "must be letters"),
                          ("id,name\nana,A\nana,B\n", "appears twice"), ("id,name,seed\nana,A,x\n", "not an integer"),
                          ("id,name,seed\nana,A,1\nben,B,1\n", "also 'ana'")):
        (tmp_path / "b.csv").write_text(text)
        with pytest.raises(ValueError, match=message):
            roster.read_roster(tmp_path / "b.csv", class_seed=1)
    (tmp_path / "c.csv").write_text("id,name\nana,A\n")
    with pytest.raises(ValueError, match="has no seed"):
        roster.read_roster(tmp_path / "c.csv")


def test_a_flat_folder_names_the_student_before_the_chapter(tmp_path):
    stems = ["ch06_direct", "ch07_multivariate", "ch07_univariate", "toy"]
    assert roster.submission_owner(tmp_path / "dan_ch06_direct.ipynb", tmp_path, stems) == ("dan", "ch06_direct")
    assert roster.submission_owner(tmp_path / "dan" / "ch06_direct.ipynb", tmp_path, stems) == ("dan", "ch06_direct")
    assert roster.submission_owner(tmp_path / "ch06_direct.ipynb", tmp_path, stems) == ("ch06_direct", "ch06_direct")
    assert roster.submission_owner(tmp_path / "dan-toy.ipynb", tmp_path, stems) == ("dan", "toy")


def test_relative_tolerances_and_the_self_check_agree():
    assert answers.is_right(403.2, 403.0, rtol=1e-3) and not answers.is_right(403.5, 403.0, rtol=1e-3)
    assert answers.is_right([-0.0680706], [-0.0680668], tol=0.0, rtol=1e-3)
    specs = {"snr": {"rtol": 1e-3}}
    data = answers.check_data({"snr": 403.0}, specs)
    assert data["snr"]["tol"] == 0.1   # a power of ten at most rtol * |reference|: it tells little of the size
    for value in (402.8, 403.0, 403.04, 403.6):
        said = answers.self_check("ex-4-3", {"snr": value}, data)["snr"] == "right"
        assert not said or answers.is_right(value, 403.0, rtol=1e-3)


def test_an_answer_computed_from_the_students_own_wrong_value_is_carried_forward():
    spec = {"n_needed": {}, "share_within": {"tol": 1e-9, "carry": {"function": "ex-2-3/share_within",
                                                                     "given": ["n_needed"]}}}
    params = {"seed": 7}
    right_n = 3202
    refs = {"n_needed": float(right_n), "share_within": carry.carried_reference(spec["share_within"], params,
                                                                               {"n_needed": float(right_n)})}
    own = carry.carried_reference(spec["share_within"], params, {"n_needed": 100.0})
    for got, expected in (({"n_needed": 100.0, "share_within": own}, (0.5, "carried forward")),
                          ({"n_needed": 100.0, "share_within": 0.5}, (0.0, "wrong: n_needed, share_within")),
                          ({"n_needed": float(right_n), "share_within": refs["share_within"]}, (1.0, "right"))):
        g = grading.Grade(student="s", path="p", parameters=params)
        grading._score(g, "ex-2-3", spec, got, refs)
        assert g.points["ex-2-3"] == expected[0] and expected[1] in g.details["ex-2-3"], g.details
    assert carry.carried_reference(spec["share_within"], params, {"n_needed": 10**9}) is None   # bounded


def _spec(stem, label, name):
    nb = nbformat.read(ROOT / "notebooks" / f"{stem}.ipynb", as_version=4)
    cell = next(c for c in nb.cells if answers.answer_label(c) == label)
    return cell.metadata["ddfilter_lite"]["answers"][name]


def test_the_chapters_tolerances_accept_every_standard_convention():
    # Ex. 6.3: the sample autocorrelation with the mean removed against the book's (issue 26's numbers)
    spec = _spec("ch06_direct", "ex-6-3", "acf1_arx")
    assert answers.is_right(-0.0680706, -0.0680668, spec.get("tol", 0), spec.get("rtol", 0)) and spec["convention"]
    assert not answers.is_right(-0.0690, -0.0680668, spec.get("tol", 0), spec.get("rtol", 0))
    assert _spec("ch06_direct", "ex-6-2", "acf_oe")["convention"] == spec["convention"]   # one convention for both
    # Ex. 4.3: a signal-to-noise ratio near 403, np.std with ddof 1 against ddof 0 on a record of 2000
    spec = _spec("ch04_lorenz", "ex-4-3", "snr_y")
    ddof0 = 403.0
    ddof1 = ddof0 * (2000 / 1999) ** 0.5
    assert answers.is_right(ddof1, ddof0, spec.get("tol", 0), spec.get("rtol", 0))
    assert not answers.is_right(ddof0 * 1.01, ddof0, spec.get("tol", 0), spec.get("rtol", 0))



def _autocorrelations(r, lags):
    """The lag-1..lags sample autocorrelations of ``r`` by four standard conventions (mean removed or not,
    each lagged sum divided by N or N - tau), written out here rather than taken from the package."""
    import numpy as np

    r = np.asarray(r, dtype=float).ravel()
    n, out = r.size, []
    for x in (r, r - r.mean()):
        for shrink in (False, True):
            out.append([(x[t:] @ x[:-t] / (n - t if shrink else n)) / (x @ x / n) for t in range(1, lags + 1)])
    return out


def test_the_residual_exercises_accept_every_convention_on_the_students_own_systems():
    """Ex. 6.2 and 6.3 on the own systems their statements draw: the four conventions agree within the
    answers' tolerance for every one of twelve seeds, and the formula's values (the other answer) do not
    pass as the sample's."""
    import numpy as np

    from ddfilter_lite.comparison.experiments import univariate_experiment
    from ddfilter_lite.direct import fit_arx, fit_oe
    from ddfilter_lite.direct.residuals import oe_residual_autocorrelation
    from ddfilter_lite.foundations.models import LinearStateSpace, stationary_initial
    from ddfilter_lite.standard.datasets import simulate_identification

    oe_spec, arx_spec = _spec("ch06_direct", "ex-6-2", "acf_oe"), _spec("ch06_direct", "ex-6-3", "acf1_arx")
    page = univariate_experiment("E3")
    formula_rejected = 0
    for seed in range(1, 13):
        rng62 = np.random.default_rng([seed, 6, 2])   # as the statement of Ex. 6.2 draws them
        a6, f6 = rng62.uniform([0.6, 0.5], [0.95, 2.0])
        n6 = int(rng62.integers(50_000, 100_001))
        plant = stationary_initial(LinearStateSpace([[a6]], page.model.C, page.model.Q, page.model.R))
        d6 = simulate_identification(plant, n6, f6 * page.Sigma_e, np.random.default_rng([seed, 6, 3])).data
        for residuals, lags, spec in ((fit_oe(d6).residuals, 3, oe_spec), (fit_arx(d6).residuals, 1, arx_spec)):
            ways = _autocorrelations(residuals, lags)
            for way in ways[1:]:
                assert answers.is_right(way, ways[0], spec.get("tol", 0), spec.get("rtol", 0)), (seed, way, ways[0])
        formula = oe_residual_autocorrelation(plant, f6 * page.Sigma_e, 3)[1:4, 0].tolist()
        sample = _autocorrelations(fit_oe(d6).residuals, 3)[0]
        formula_rejected += not answers.is_right(formula, sample, oe_spec.get("tol", 0), oe_spec.get("rtol", 0))
    assert formula_rejected >= 10, formula_rejected

def test_an_answer_is_found_in_its_section_even_without_the_tagged_cell(tmp_path):
    report = teaching.export_notebooks(tmp_path / "export", source_dir=toy_source(tmp_path / "src"),
                                       parameters={"seed": 5})
    nb = nbformat.read(report.student[0], as_version=4)
    cell = answer_cell(nb, "ex-9-1")
    cell.metadata["tags"] = []   # the tag deleted: the section still opens at the statement
    cell.source = "x = 1.5"
    refs = {"ex-9-1": {"x": {"tol": 1e-6}}, "ex-9-2": {"verdict": {}, "n_big": {}},
            "ex-9-3": {"shift": {"probe": [[0.0]], "tol": 1e-9}}}
    prepared, found = answers.prepare(nb, reference_specs=refs)
    assert list(found) == ["ex-9-1", "ex-9-2", "ex-9-3"]
    sources = [c.source for c in prepared.cells]
    captures = [i for i, c in enumerate(prepared.cells) if answers.CAPTURE_TAG in c.metadata.get("tags", [])]
    assert len(captures) == 3 and captures[0] > sources.index("x = 1.5")
    statement_92 = next(i for i, s in enumerate(sources) if "**Exercise 9.2**" in s)
    assert captures[0] < statement_92 < captures[1]   # each capture closes its own section


def test_a_notebook_that_outlives_its_total_time_is_killed(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbformat.v4.new_code_cell("import time\ntime.sleep(2)") for _ in range(10)]   # each within its limit
    start = time.monotonic()
    _, errors = answers.execute_captured(nb, tmp_path, timeout=5, sandbox="process", total_timeout=5)
    assert time.monotonic() - start < 5 + 12
    assert any("longer than its 5 s" in v for _, _, v in errors), errors
    assert sum(bool(c.get("outputs")) or c.get("execution_count") is not None for c in nb.cells) < 10


def test_a_class_is_compared_for_copies_in_well_under_a_second_a_pair():
    lines = [f"x{i} = np.mean(data[{i}]) * {i / 7:.4f}" for i in range(150)]
    grades = [grading.Grade(student=f"s{k}", path=f"s{k}/c.ipynb", notebook="c",
                            own_code="\n".join(lines if k < 2 else [f"y{i}_{k} = np.std(z[{i}]) + {k}" for i in range(150)]))
              for k in range(30)]
    grades[2].own_code = "\n".join(lines[:140] + [f"z{i} = 0" for i in range(10)])   # 93 % the same: not flagged
    start = time.monotonic()
    pairs = grading.flag_similar(grades)
    assert time.monotonic() - start < 5
    assert pairs == [("s0/c.ipynb", "s1/c.ipynb", 1.0)]
    assert grades[0].notes == ["similar to s1/c.ipynb (own code 100 % the same)"] and not grades[2].notes


@needs_bwrap
def test_a_reference_of_another_version_of_the_chapter_is_recomputed_and_reported(attacked_class, tmp_path):
    refs = tmp_path / "references"
    shutil.copytree(attacked_class["out"] / "references", refs)
    src = tmp_path / "src"
    shutil.copytree(attacked_class["src"], src)
    seed = attacked_class["seeds"]["ana"]
    before = answers.load_reference(refs, "toy", {"seed": seed},
                                    source=answers.source_digest(attacked_class["src"] / "toy.ipynb"))
    assert before is not None                                 # the export's references hold for its chapter
    nb = nbformat.read(src / "toy.ipynb", as_version=4)
    nb.cells.append(nbformat.v4.new_markdown_cell("A note the teacher added after the export."))
    nbformat.write(nb, src / "toy.ipynb")                     # the chapter changed since its references
    with pytest.raises(answers.StaleReferenceError, match="another version of toy"):
        answers.load_reference(refs, "toy", {"seed": seed}, source=answers.source_digest(src / "toy.ipynb"))
    subs = tmp_path / "subs"
    shutil.copytree(attacked_class["subs"] / "ana", subs / "ana")
    lines = []
    grades = grading.grade_submissions(subs, tmp_path / "grades", timeout=20, source_dir=src,
                                       references=refs, roster=attacked_class["roster"], log=lines.append)
    assert grades[0].points == {"ex-9-1": 1.0, "ex-9-2": 1.0, "ex-9-3": 1.0}
    assert any("another version of toy" in line for line in lines), lines
    assert answers.load_reference(refs, "toy", {"seed": seed}, source=answers.source_digest(src / "toy.ipynb"))


def test_the_sandbox_gets_the_graders_compiled_kernels(tmp_path, monkeypatch):
    """The grader's numba cache (./run's NUMBA_CACHE_DIR, inside the checkout) is copied into the
    kernel's private home, where the kernel's NUMBA_CACHE_DIR points: a submission loads the compiled
    kernels instead of compiling them all again (a fresh clone has none beside the sources)."""
    cache = tmp_path / "numba"
    (cache / "direct_0123abcd").mkdir(parents=True)
    (cache / "direct_0123abcd" / "oe._oe_kernel-147.py311.nbi").write_bytes(b"index")
    (cache / "direct_0123abcd" / "oe._oe_kernel-147.py311.1.nbc").write_bytes(b"code")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    box = sandbox.Sandbox.create("process")
    try:
        box.seed_caches()
        inside = Path(box.environment()["NUMBA_CACHE_DIR"].replace("/home/student", str(box.home)))
        assert (inside / "direct_0123abcd" / "oe._oe_kernel-147.py311.1.nbc").read_bytes() == b"code"
        assert (inside / "direct_0123abcd" / "oe._oe_kernel-147.py311.nbi").read_bytes() == b"index"
    finally:
        box.cleanup()
