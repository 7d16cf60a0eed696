"""The figures of one run: every one has a title and axis labels with units."""

from pathlib import Path

import pytest

from wmr_opt.report import sim_figures
from wmr_opt.report.figures import save_figure
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


@pytest.fixture(scope="module")
def run():
    scenario = load_scenario(PAPER)
    return scenario, scenario.run(record=True).trace


def test_run_figures_have_titles_and_labelled_axes_with_units(run, tmp_path, monkeypatch):
    scenario, trace = run
    seen = []

    def recording_save(fig, folder, name, fmt="png", dpi=120):
        seen.append((name, [(ax.get_title(), ax.get_xlabel(), ax.get_ylabel())
                            for ax in fig.axes]))
        return save_figure(fig, folder, name, fmt, dpi)

    monkeypatch.setattr(sim_figures, "save_figure", recording_save)
    files = sim_figures.plot_run(trace, scenario.robot, tmp_path, fmt="png")
    assert [f.name for f in files] == [f"{name}.png" for name, _ in seen]
    assert all(f.stat().st_size > 1000 for f in files)
    assert len(seen) == 11  # Figs. 11-19 of the paper, the path and the torques
    for name, axes in seen:
        assert any(title for title, _, _ in axes), f"{name}: no title"
        for _, xlabel, ylabel in axes:
            for label in (xlabel, ylabel):
                if label:  # a twin axis shares the x axis of its host
                    assert label.endswith("]") and "[" in label, f"{name}: {label!r}"
        assert all(ylabel for _, _, ylabel in axes), f"{name}: an unlabelled y axis"
        assert any(xlabel for _, xlabel, _ in axes), f"{name}: no x label"


def test_plot_run_refuses_an_unknown_format(run, tmp_path):
    scenario, trace = run
    with pytest.raises(ValueError, match="'jpg'"):
        sim_figures.plot_run(trace, scenario.robot, tmp_path, fmt="jpg")
