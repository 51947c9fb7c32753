"""The figures: labels that do not sit on each other, legends that say what the lines are."""

from __future__ import annotations

from twin import plotting, sim
from twin.sim.compare import compare


def test_instants_at_one_place_share_one_label(tmp_path):
    simulation = sim.build("table3")
    run = sim.run(simulation, 60.0)  # a closed path: it ends where it began
    fig = plotting.plot_motion(run, simulation.plant.params, tmp_path / "motion.png")
    labels = [t.get_text() for t in fig.axes[0].texts]
    assert "0 s, 60 s" in labels and "0 s" not in labels and "60 s" not in labels
    assert len(labels) == len(set(labels)) == 5
    assert (tmp_path / "motion.png").stat().st_size > 10_000


def test_the_comparison_legend_names_each_axis_once(tmp_path):
    comparison = compare(sim.scenario("table3"), 20.0)
    fig = plotting.plot_comparison(comparison, tmp_path / "compare.png")
    errors = next(ax for ax in fig.axes if ax.get_title().startswith("tracking errors"))
    assert [t.get_text() for t in errors.get_legend().get_texts()] == ["e_x [m]", "e_y [m]", "e_phi [rad]"]
