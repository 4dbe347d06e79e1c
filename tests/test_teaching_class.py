"""A class of three from a roster: exported, submitted and graded with one command each, from outside the checkout."""

import csv
import json
import os
import subprocess
from pathlib import Path

import nbformat
from test_grading import answer_cell, toy_source

ROOT = Path(__file__).resolve().parents[1]

RIGHT = {"ex-9-1": "x = np.random.default_rng([seed, 91]).normal()",
         "ex-9-2": "verdict = 'yes' if x > 0 else 'no'\n"
                   "n_big = int(np.sum(np.random.default_rng([seed, 92]).normal(size=100) > 1))",
         "ex-9-3": "def shift(a):\n    return a + x"}


def _run(args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "DDFILTER_CALLER_PWD"}
    proc = subprocess.run([str(ROOT / "run"), *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def test_a_class_of_three_is_exported_and_graded_from_outside_the_checkout(tmp_path):
    toy_source(tmp_path / "chapters")
    (tmp_path / "class.csv").write_text("id,name,email\nana,Ana Lima,ana@example.org\nben,Ben Okafor,\n"
                                        "cy,Cy Young,cy@example.org\n")
    out = _run(["export", "--roster", "class.csv", "--class-seed", "17", "--notebooks", "chapters",
                "--out", "handout"], cwd=tmp_path)
    assert "3 students' notebooks in " in out.stdout
    klass = json.loads((tmp_path / "handout" / "roster.json").read_text())
    seeds = {s["id"]: s["seed"] for s in klass["students"]}
    assert len(set(seeds.values())) == 3 and klass["class_seed"] == 17 and klass["notebooks"] == ["toy"]
    for sid, edits in (("ana", RIGHT), ("ben", {**RIGHT, "ex-9-3": "def shift(a):\n    return a"}), ("cy", {})):
        nb = nbformat.read(tmp_path / "handout" / "students" / sid / "toy.ipynb", as_version=4)
        assert nb.metadata["ddfilter_lite"]["export"]["parameters"] == {"seed": seeds[sid]}
        for label, source in edits.items():
            answer_cell(nb, label).source = source
        (tmp_path / "subs").mkdir(exist_ok=True)
        nbformat.write(nb, tmp_path / "subs" / f"{sid}_toy.ipynb")   # a flat folder, as an LMS hands them back
    graded = _run(["grade", "subs", "--roster", "handout/roster.json", "--notebooks", "chapters", "--out", "grades",
                   "--timeout", "60", "--jobs", "2"], cwd=tmp_path)
    assert "graded 3 notebooks" in graded.stdout, graded.stdout
    with open(tmp_path / "grades" / "lms.csv", newline="") as f:
        rows = {r["id"]: r for r in csv.DictReader(f)}
    assert {k: (r["total"], r["name"]) for k, r in rows.items()} == {
        "ana": ("3.0", "Ana Lima"), "ben": ("2.0", "Ben Okafor"), "cy": ("0.0", "Cy Young")}
    assert rows["ben"]["toy ex-9-3"] == "0.0" and rows["ben"]["toy ex-9-1"] == "1.0"
    feedback = sorted(p.name for p in (tmp_path / "grades" / "feedback").iterdir())
    assert feedback == ["ana.md", "ben.md", "cy.md"]
    assert "`shift`: wrong" in (tmp_path / "grades" / "feedback" / "ben.md").read_text()
    assert not (ROOT / "grades").exists() and not (ROOT / "handout").exists()   # nothing written into the checkout
