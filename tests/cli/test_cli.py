import json
import subprocess
import sys

import numpy as np

from twin import sim
from twin.cli import main


def test_simulate_writes_the_csv_and_figure(tmp_path, capsys):
    out, plot = tmp_path / "run.csv", tmp_path / "run.png"
    assert main(["simulate", "table2", "--duration", "2", "--out", str(out), "--plot", str(plot)]) == 0
    text = capsys.readouterr().out
    assert "max |e|" in text and "final e" in text and "max |u|" in text
    lines = out.read_text().splitlines()
    assert lines[0] == ",".join(sim.CSV_COLUMNS) and len(lines) == 1 + 101
    assert plot.stat().st_size > 10_000
    expected = sim.run(sim.build("table2"), 2.0)
    assert np.allclose(sim.Run.read_csv(out).e, expected.e, rtol=0, atol=1e-15)


def test_simulate_takes_gains_and_models(tmp_path, capsys):
    assert main(["simulate", "circle", "--duration", "1", "--kp", "4", "--kv", "4", "4", "4"]) == 0
    assert "circle" in capsys.readouterr().out


def test_bad_parameter_file_names_the_field(tmp_path, capsys):
    path = tmp_path / "robot.toml"
    path.write_text("m = -3.0\n")
    assert main(["simulate", "table2", "--params", str(path)]) == 2
    assert "m: must be positive" in capsys.readouterr().err


def test_reproduce_writes_the_section_6_figures(tmp_path):
    web = tmp_path / "web"
    assert main(["reproduce", "--out", str(tmp_path), "--web-runs", str(web)]) == 0
    for name in ("table2.viser", "table3.viser"):
        assert (web / name).stat().st_size > 10_000, name
    assert {r["file"] for r in json.loads((web / "index.json").read_text())["runs"]} == {"table2.viser", "table3.viser"}
    for name in ("table2.csv", "table3.csv", "fig10_table2_motion.png", "fig11_table2_errors.png",
                 "fig12_table3_motion.png", "fig13_table3_errors.png", "fig14_table3_topviews.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
    assert len((tmp_path / "table3.csv").read_text().splitlines()) == 1 + 3001


def test_python_dash_m_and_bench_run():
    version = subprocess.run([sys.executable, "-m", "twin", "--version"], capture_output=True, text=True, check=True)
    assert version.stdout.startswith("omnitwin ")
    bench = subprocess.run([sys.executable, "-m", "twin", "bench", "--quick", "--only", "model"], capture_output=True,
                           text=True, timeout=120, check=True)
    assert "forward, one robot" in bench.stdout and "machine:" in bench.stdout


def test_foxglove_sdks_own_lines_are_let_through_once_a_second_per_logger(monkeypatch):
    """The sdk logs a line per bad frame or broken pipe of a client (35 000 lines for 50 000
    garbage frames): the CLI's logging lets one a second through per logger, and says how many
    it left out; the twin's own lines are not touched."""
    import logging

    from twin.cli import _common

    clock = [100.0]
    monkeypatch.setattr(_common.time, "monotonic", lambda: clock[0])
    seen: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: seen.append(f"{record.name}: {record.getMessage()}")
    handler.addFilter(_common._PerSecond("foxglove"))
    sdk, ours = logging.getLogger("foxglove.websocket.poller"), logging.getLogger("twin.test")
    for logger in (sdk, ours):
        logger.addHandler(handler)
        logger.propagate = False
    try:
        for i in range(500):
            sdk.error("bad frame %d", i)
            ours.warning("ours %d", i)
        clock[0] += 1.0
        sdk.error("bad frame %d", 500)
    finally:
        for logger in (sdk, ours):
            logger.removeHandler(handler)
            logger.propagate = True
    assert [line for line in seen if line.startswith("foxglove")] == [
        "foxglove.websocket.poller: bad frame 0",
        "foxglove.websocket.poller: bad frame 500 (and 499 more from foxglove.websocket.poller since the last one "
        "shown)"]
    assert len([line for line in seen if line.startswith("twin.test")]) == 500
