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
    ax.set(xlabel="day", ylabel="weight (kg)")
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
    ax.set(xlabel="day", ylabel="weight (kg)")
    figures.show_figure(fig, "2.4", dpi=600)
    image, caption = shown
    assert image.data == (tmp_path / "fig-2-4.png").read_bytes()  # the file just written, bit for bit
    png_width = int.from_bytes(image.data[16:20], "big")
    assert image.width == round(png_width * figures.SCREEN_DPI / 600) and 600 < png_width < 3.0 * 600 + 240
    assert "**Figure 2.4**" in caption.data
    assert not plt.fignum_exists(fig.number)


def test_figure_markdown_directive():
    info = figures.figure_registry()["2.5c"]
    text = figures.figure_markdown(info, "../figures")
    assert text.startswith("```{figure} ../figures/fig-2-5c.png\n")
    assert ":name: fig-2-5c" in text and "**Figure 2.5c** (thesis p. 21)" in text
    assert ":width: 100%" in text  # the column's width, at which lint_figure sizes the text


def test_a_figure_drawn_for_the_book_says_so_instead_of_a_thesis_page():
    info = figures.figure_registry()["1.1"]
    assert info.note and "the thesis has no Figure 1.1" in info.note
    text = figures.figure_markdown(info, "../figures")
    assert f"**Figure 1.1** ({info.note})." in text and "thesis p. 14)" not in text


def test_registry_file_is_valid_json_with_pages():
    data = json.loads((figures.thesis_data.data_dir() / "thesis_figures.json").read_text())
    assert all(isinstance(e["page"], int) and e["page"] > 0 for e in data["figures"])


# -- the figure lint: planted bad figures ----------------------------------------------------

def _good(width=6.4):
    fig, ax = plt.subplots(figsize=(width, 3.6))
    ax.plot([0, 1, 2], [1, 3, 2], "o-", label="readings")
    ax.set_xlabel("day")
    ax.set_ylabel("weight (kg)")
    ax.legend(fontsize=9)
    return fig, ax


def test_a_clean_figure_passes_the_lint():
    fig, _ = _good()
    assert figures.lint_figure(fig) == []
    plt.close(fig)


def test_an_axis_with_data_but_no_label_is_found():
    fig, ax = _good()
    ax.set_ylabel("")
    (problem,) = figures.lint_figure(fig)
    assert "the y axis shows a scale but has no label" in problem
    ax.set_xlabel("")
    assert len(figures.lint_figure(fig)) == 2
    # a registered diagram, and an axis without a scale (no tick labels), need no label
    assert figures.lint_figure(fig, diagram=True) == []
    ax.set_yticks([])
    assert len(figures.lint_figure(fig)) == 1
    plt.close(fig)


def test_a_label_on_a_shared_panel_of_the_same_row_or_column_counts():
    fig, axes = plt.subplots(2, 2, figsize=(6.4, 5), sharex="col", sharey="row")
    for ax in axes.flat:
        ax.plot([0, 1], [0, 1])
    axes[1, 0].set_xlabel("lag")
    axes[1, 1].set_xlabel("lag")
    axes[0, 0].set_ylabel("autocorrelation")
    axes[1, 0].set_ylabel("cross-correlation")
    assert figures.lint_figure(fig) == []
    axes[1, 1].set_xlabel("")
    (problem,) = figures.lint_figure(fig)
    assert problem.startswith("panel 4") and "x axis" in problem
    plt.close(fig)


def test_a_colourbar_needs_a_label():
    import numpy as np

    fig, ax = _good()
    im = ax.imshow(np.eye(3), extent=(0, 2, 0, 3))
    cb = fig.colorbar(im)
    assert figures.lint_figure(fig) == ["panel 2: the colourbar has no label"]
    cb.set_label("spectral radius")
    assert figures.lint_figure(fig) == []
    plt.close(fig)


@pytest.mark.parametrize("plant", ["no line no marker", "zero marker size", "transparent", "white on white",
                                   "empty patch", "no data", "off the axes", "hidden"])
def test_a_legend_entry_without_a_visible_mark_is_found(plant):
    from matplotlib.patches import Patch

    fig, ax = _good()
    handles = None
    if plant == "no line no marker":
        ax.plot([0, 2], [2, 2], ls="none", marker="none", label="ghost")
    elif plant == "zero marker size":
        ax.plot([0, 2], [2, 2], ls="none", marker="o", ms=0, label="ghost")
    elif plant == "transparent":
        ax.plot([0, 2], [2, 2], alpha=0.0, label="ghost")
    elif plant == "white on white":
        ax.plot([0, 2], [2, 2], color="white", label="ghost")
    elif plant == "empty patch":
        handles = [*ax.get_legend_handles_labels()[0], Patch(facecolor="none", edgecolor="none", label="ghost")]
    elif plant == "no data":
        ax.plot([], [], "s", color="red", label="ghost")
    elif plant == "off the axes":
        ax.plot([0, 2], [50, 50], color="red", label="ghost")
        ax.set_ylim(0, 4)
    elif plant == "hidden":
        (line,) = ax.plot([0, 2], [2, 2], color="red", label="ghost")
        line.set_visible(False)
    ax.legend(handles=handles, fontsize=9)
    problems = figures.lint_figure(fig)
    assert len(problems) == 1 and problems[0].startswith("legend entry 'ghost'"), problems
    plt.close(fig)


def test_a_proxy_patch_standing_for_a_drawn_box_is_a_visible_entry():
    from matplotlib.patches import Patch

    fig, ax = _good()
    ax.legend(handles=[Patch(facecolor="#e6b800", alpha=0.75, label="solution")], fontsize=9)
    assert figures.lint_figure(fig) == []
    plt.close(fig)


@pytest.mark.parametrize("text, found", [
    ("x-hat and x_hat", "'x-hat'"), ("Standard QhatRhat", "'Qhat"), ("xhat", "'xhat'"), ("var(w) = Q^2", "'^'"),
    ("theta_0", "'theta_0'"), ("sigma of e", "'sigma'"), ("mean +- 2 s.e.", "'+-'"), ("||A_hat||_2", "'A_hat'"),
    ("2 sigma/sqrt(n)", "'sigma'"),
])
def test_maths_typed_as_plain_text_is_found(text, found):
    fig, ax = _good()
    ax.set_title(text, fontsize=10)
    problems = figures.lint_figure(fig)
    assert problems and all(text in p for p in problems) and any(found in p for p in problems), problems
    plt.close(fig)


@pytest.mark.parametrize("text", [r"$\hat{x}_k$ and $\hat{Q}\hat{R}$", r"$\|\hat{A}\|_2$", "what is that",
                                  r"mean $\pm 2$ s.e., $\theta_0$", "NRMSE fit (%)"])
def test_maths_in_mathtext_and_plain_words_pass(text):
    fig, ax = _good()
    ax.set_title(text, fontsize=10)
    assert figures.lint_figure(fig) == []
    plt.close(fig)


def test_text_too_small_at_the_displayed_width_is_found():
    fig, ax = _good(width=12.0)  # a 12 in figure in a 672 px column: 9 pt is 7 px
    problems = figures.lint_figure(fig)
    assert problems and all("px on screen" in p for p in problems)
    assert figures.lint_figure(fig, min_text_px=6.0) == []
    fig.set_size_inches(6.4, 3.6)
    assert figures.lint_figure(fig) == []
    plt.close(fig)


def test_a_saved_image_below_twice_its_displayed_width_is_found():
    assert figures.lint_resolution(2 * figures.WIDEST_PX) == []
    (problem,) = figures.lint_resolution(2 * figures.WIDEST_PX - 1)
    assert "below 2x its displayed width" in problem


def test_show_figure_refuses_a_bad_figure_and_records_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    fig, ax = _good()
    ax.set_xlabel("")
    with pytest.raises(figures.FigureLintError, match="(?s)Figure 2.4 does not pass the figure lint.*x axis"):
        figures.show_figure(fig, "2.4")
    fig, _ = _good()
    with pytest.raises(figures.FigureLintError, match="below 2x"):
        figures.show_figure(fig, "2.4", dpi=200)   # 1280 px, for a column up to 800 px wide
    assert not (tmp_path / "fig-2-4.png").exists() and figures.read_manifest(tmp_path) == []
    fig, _ = _good()
    figures.show_figure(fig, "2.4")                # the default dpi: sharp
    assert figures.png_width(tmp_path / "fig-2-4.png") >= 2 * figures.WIDEST_PX


def test_the_registered_diagrams_are_the_schemes():
    diagrams = {n for n, info in figures.figure_registry().items() if info.diagram}
    assert diagrams == {"3.1", "3.3", "4.1", "4.2", "4.3"}


def test_vertical_lines_and_scatters_count_as_drawn_when_in_view():
    fig, ax = _good()
    ax.vlines(1.0, 1.5, 2.5, color="black", label="residual")          # zero width, still drawn
    ax.scatter([1.5], [2.0], color="red", label="point")
    ax.legend(fontsize=9)
    assert figures.lint_figure(fig) == []
    ax.scatter([1.5], [90.0], color="green", label="far point")        # outside the view
    ax.set_ylim(0, 4)
    ax.legend(fontsize=9)
    (problem,) = figures.lint_figure(fig)
    assert problem.startswith("legend entry 'far point'")
    plt.close(fig)


def test_overlapping_tick_labels_are_found():
    fig, ax = _good()
    ax.set_xscale("log")
    ax.plot([200, 1000, 6000], [1, 2, 3])   # less than two decades: the minor ticks are labelled
    ax.set_xticks([200, 210, 1000], ["200", "210", "1000"])
    problems = figures.lint_figure(fig)
    assert any("tick labels '200' and '210' of the x axis overlap" in p for p in problems), problems
    plt.close(fig)


def test_the_default_dpi_makes_every_figure_wide_enough(tmp_path, monkeypatch):
    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    for width in (2.0, 3.3, 6.4):   # a narrow figure's tight box moves most with the dpi
        fig, ax = _good(width=width)
        ax.legend(fontsize=7)
        ax.tick_params(labelsize=7)
        ax.xaxis.label.set_size(7)
        ax.yaxis.label.set_size(7)
        figures.show_figure(fig, "2.4")
        assert figures.png_width(tmp_path / "fig-2-4.png") >= 2 * figures.WIDEST_PX
