"""Figure registry, saving under the thesis number, manifest records."""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from booktools import figures  # noqa: E402

CHAPTER_2 = ["2.1a", "2.1b", "2.1c", "2.2", "2.3a", "2.3b", "2.4", "2.5a", "2.5b", "2.5c"]


def test_filenames():
    assert figures.figure_filename("2.5c") == "fig-2-5c.png"
    assert figures.figure_filename("7.14") == "fig-7-14.png"
    with pytest.raises(ValueError, match="looks like '2.5c'"):
        figures.figure_filename("Fig 2.5")


def test_registry_covers_every_thesis_figure_of_chapter_2():
    reg = figures.figure_registry()
    for number in CHAPTER_2:
        assert reg[number].notebook == "ch02_intuition"
        assert reg[number].caption
    # the thesis List of Figures has 2.1-2.5, 3.1-3.3, 4.1-4.5, 7.1-7.14
    top = {n.rstrip("abc") for n, f in reg.items() if f.note is None}  # not the figures drawn for the book
    expected = {f"2.{i}" for i in range(1, 6)} | {f"3.{i}" for i in range(1, 4)}
    expected |= {f"4.{i}" for i in range(1, 6)} | {f"7.{i}" for i in range(1, 15)}
    assert top == expected


def test_show_figure_saves_and_records(tmp_path, monkeypatch):
    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    monkeypatch.setenv(figures.ENV_RUN_ID, "run-1")
    monkeypatch.setenv(figures.ENV_NOTEBOOK, "nb")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    rec = figures.show_figure(fig, "2.4")
    assert (tmp_path / "fig-2-4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (logged,) = figures.read_manifest(tmp_path)
    assert logged == rec and rec.run_id == "run-1" and rec.notebook == "nb" and rec.figure == "2.4"
    assert not plt.fignum_exists(fig.number)  # closed after saving
    with pytest.raises(KeyError, match="not in data/thesis_figures.json"):
        figures.show_figure(plt.figure(), "9.9")
    plt.close("all")


def test_outside_the_build_the_saved_png_is_shown_not_drawn_again(tmp_path, monkeypatch):
    import IPython
    import IPython.display

    shown = []
    monkeypatch.setattr(IPython, "get_ipython", lambda: object())  # as in a notebook kernel
    monkeypatch.setattr(IPython.display, "display", lambda obj: shown.append(obj))
    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    monkeypatch.delenv(figures.ENV_RUN_ID, raising=False)
    fig, ax = plt.subplots(figsize=(3.0, 2.0))
    ax.plot([0, 1], [0, 1])
    figures.show_figure(fig, "2.4", dpi=150)
    image, caption = shown
    assert image.data == (tmp_path / "fig-2-4.png").read_bytes()  # the file just written, bit for bit
    png_width = int.from_bytes(image.data[16:20], "big")
    assert image.width == round(png_width * figures.SCREEN_DPI / 150) and 150 < png_width < 3.0 * 150 + 60
    assert "**Figure 2.4**" in caption.data
    assert not plt.fignum_exists(fig.number)


def test_figure_markdown_directive():
    info = figures.figure_registry()["2.5c"]
    text = figures.figure_markdown(info, "../figures")
    assert text.startswith("```{figure} ../figures/fig-2-5c.png\n")
    assert ":name: fig-2-5c" in text and "**Figure 2.5c** (thesis p. 21)" in text


def test_a_figure_drawn_for_the_book_says_so_instead_of_a_thesis_page():
    info = figures.figure_registry()["1.1"]
    assert info.note and "the thesis has no Figure 1.1" in info.note
    text = figures.figure_markdown(info, "../figures")
    assert f"**Figure 1.1** ({info.note})." in text and "thesis p. 14)" not in text


def test_registry_file_is_valid_json_with_pages():
    data = json.loads((figures.thesis_data.data_dir() / "thesis_figures.json").read_text())
    assert all(isinstance(e["page"], int) and e["page"] > 0 for e in data["figures"])
