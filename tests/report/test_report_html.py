"""The study report: Jinja2 templates with autoescaping, rendered from a real smoke store."""

import json
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.report import study_figures
from wmr_opt.report.figures import save_figure
from wmr_opt.report.html import format_value, render
from wmr_opt.report.units import shown

STUDIES = Path(__file__).resolve().parents[2] / "studies"
EVIL = "<script>alert(1)</script> & <b>bold</b>"
COUNT_LABELS = {"generation", "evaluation", "number of samples"}


class _Page(HTMLParser):
    """Headings, image sources, external references and visible text of a page."""

    def __init__(self, text):
        super().__init__(convert_charrefs=True)
        self.h2, self.img, self.external, self.text, self._tag = [], [], [], [], None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self._tag = tag
        for key, value in attrs:
            if key in ("src", "href") and ("//" in value or value.startswith("http")):
                self.external.append(value)
        if tag == "img":
            self.img.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        self._tag = None

    def handle_data(self, data):
        if self._tag == "h2":
            self.h2.append(data)
        self.text.append(data)


@pytest.fixture(scope="module")
def worst_case(tmp_path_factory):
    """A worst-case smoke study whose description holds markup; figures' labels recorded."""
    root = tmp_path_factory.mktemp("report")
    text = (STUDIES / "worst_case_smoke.toml").read_text()
    text = text.replace('scenario = "paper.toml"',
                        f"scenario = '{STUDIES / 'paper.toml'}'\ndescription = '{EVIL}'")
    assert EVIL in text
    (root / "spec.toml").write_text(text)
    figures = []

    def recording_save(fig, folder, name, fmt="png", dpi=120):
        axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        figures.append((name, [(ax.get_title(), ax.get_xlabel(), ax.get_ylabel())
                               for ax in axes]))
        return save_figure(fig, folder, name, fmt, dpi)

    out = root / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(study_figures, "save_figure", recording_save)
        res = CliRunner().invoke(cli, ["study", "run", str(root / "spec.toml"), "--out",
                                       str(out), "--workers", "0", "--quiet"])
    assert res.exit_code == 0, res.output
    return out, figures


def test_report_has_its_sections_local_figures_and_the_analysis_numbers(worst_case):
    out, _ = worst_case
    page_text = (out / "report" / "index.html").read_text(encoding="utf-8")
    page = _Page(page_text)
    assert page.h2 == ["Monte Carlo", "Worst-case search", "Resolved spec"]
    assert page.img == ["Monte_Carlo_histograms.png", "worstcase_history.png"]
    assert all((out / "report" / name).stat().st_size > 1000 for name in page.img)
    assert page.external == [] and "<link" not in page_text and "<script" not in page_text
    summary = json.loads((out / "summary.json").read_text())
    text = " ".join("".join(page.text).split())
    bound = summary["montecarlo"]["failure_upper_95"]
    assert f"upper bound on the failure probability: {bound:.4g};" in text
    search = summary["search"]
    sh = shown(search["metric"])  # in the pages' unit, named in words and by its key
    assert f"Worst {sh.quantity} ({search['metric']}) = {sh.factor * search['value']:.4g} " \
           f"{sh.unit} after {search['evaluations']} simulations" in text


def test_markup_in_the_spec_is_escaped(worst_case):
    out, _ = worst_case
    page_text = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert "<script>" not in page_text and "<b>bold</b>" not in page_text
    assert "&lt;script&gt;alert(" in page_text and "&amp; &lt;b&gt;bold" in page_text
    # the visible text is the description as written, in the paragraph and in the spec
    assert "".join(_Page(page_text).text).count(EVIL) == 2


def test_report_command_rewrites_the_same_page(worst_case):
    out, _ = worst_case
    before = (out / "report" / "index.html").read_text(encoding="utf-8")
    res = CliRunner().invoke(cli, ["study", "report", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "report" / "index.html").read_text(encoding="utf-8") == before


def test_every_report_figure_has_a_title_and_labelled_axes_with_units(worst_case):
    _, figures = worst_case
    assert [name for name, _ in figures] == ["Monte_Carlo_histograms", "worstcase_history"]
    for name, axes in figures:
        assert axes, name
        for title, xlabel, ylabel in axes:
            assert title, f"{name}: no title"
            for label in (xlabel, ylabel):
                assert label in COUNT_LABELS or ("[" in label and label.endswith("]")), \
                    f"{name}: axis label {label!r} has no unit"


def test_format_value_matches_the_report_conventions():
    assert format_value(True) == "yes" and format_value(False) == "no"
    assert format_value(0.000123456) == "0.0001235"
    assert format_value(float("nan")) == "–"
    assert format_value(float("inf")) == "∞" and format_value(float("-inf")) == "-∞"
    assert format_value([1.0, 2.5, float("nan")]) == "[1, 2.5, –]"
    assert format_value(12345) == "12345"
    assert format_value("<i>") == "<i>"  # plain text: the template escapes it


def test_table_macro_escapes_headers_and_cells():
    html = render("region.html", section={
        "figure": "a.png", "table": {"headers": ["<th>"], "rows": [["<script>", 0.5]]}})
    assert "<th>&lt;th&gt;</th>" in html
    assert "<td>&lt;script&gt;</td><td>0.5</td>" in html
    assert '<img src="a.png" alt="a.png">' in html


def test_save_figure_writes_closes_and_refuses_unknown_formats(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    path = save_figure(fig, tmp_path, "line", "svg")
    assert path == tmp_path / "line.svg" and path.read_text().lstrip().startswith("<?xml")
    assert not plt.fignum_exists(fig.number)
    fig2, _ = plt.subplots()
    with pytest.raises(ValueError, match="'line2'.*'jpg'"):
        save_figure(fig2, tmp_path, "line2", "jpg")
    assert not plt.fignum_exists(fig2.number) and not (tmp_path / "line2.jpg").exists()


def test_metric_label_gives_units():
    assert study_figures.metric_label("torque_variation_Nm_per_s") == \
        "torque_variation_Nm_per_s [N m/s]"
    assert study_figures.metric_label("t_settle_1mm_s") == "t_settle_1mm_s [s]"
    assert study_figures.metric_label("saturation_fraction") == "saturation_fraction [-]"
