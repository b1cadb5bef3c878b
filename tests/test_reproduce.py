"""The reproduction: report rendering, the stage log, the figures' stored probes, the layering
of pipeline/ under reports/ and cli/, and (slow) a micro-scale run end to end."""

from __future__ import annotations

import base64
import json
import math

import pytest

from figure_checks import assert_figure
from forcealign.control.record import ProbeResult
from forcealign.fasten.config import FasteningConfig
from forcealign.pipeline.records import read_probes, write_probes
from forcealign.pipeline.scales import ReproduceScale, RobustnessScale, ScanTurnScale, XyStudyScale, load_scale, scale_names
from forcealign.pipeline.stages import STATE_FILE, StageLog
from forcealign.pipeline.xy_study import XyStudyConfig
from forcealign.reports.report import Code, Heading, Image, Link, Paragraph, Table, render_html, render_markdown

PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg=="
)


def test_markdown_links_files_and_html_embeds_them(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "f.png").write_bytes(PNG)
    blocks = [
        Heading("Title <1>", 1), Paragraph("a & b"), Code("forcealign reproduce"),
        Table(["x", "y"], [["1", "<2>"]]), Image("figures/f.png", "Figure 1"), Link("recordings/r.html", "recording"),
    ]
    markdown = render_markdown(blocks)
    assert "# Title <1>" in markdown and "| 1 | <2> |" in markdown and "![Figure 1](figures/f.png)" in markdown
    page = render_html(blocks, tmp_path, "t")
    assert f"data:image/png;base64,{base64.b64encode(PNG).decode()}" in page
    assert 'src="figures' not in page  # self-contained: no image is fetched from a file
    assert "Title &lt;1&gt;" in page and "a &amp; b" in page and "<td>&lt;2&gt;</td>" in page
    assert '<a href="recordings/r.html">' in page


def test_stage_log_keeps_the_time_of_the_run_that_did_the_work(tmp_path):
    scale = {"name": "demo", "trials": 20}
    log = StageLog(tmp_path, scale)
    assert log.run("collect a", "cmd", lambda: ("first", True), inputs=(1, 2)) == "first"
    seconds = log.stages["collect a"]["seconds"]
    again = StageLog(tmp_path, scale)
    assert again.unchanged("collect a", [1, 2]) and not again.unchanged("collect a", [1, 3])
    again.run("collect a", "cmd", lambda: ("second", False))
    stored = json.loads((tmp_path / STATE_FILE).read_text())["stages"]["collect a"]
    assert stored["seconds"] == seconds and stored["reused"] is True
    with pytest.raises(ValueError, match="scale 'demo', not 'small'"):
        StageLog(tmp_path, {"name": "small"})
    with pytest.raises(ValueError, match="an earlier definition of scale 'demo' \\(it differs in trials\\)"):
        StageLog(tmp_path, {"name": "demo", "trials": 50})


def test_the_figures_probes_read_back_as_they_were_written(tmp_path):
    probe = ProbeResult(status="ok", error="", screw_pose=(0.6, 0.0, 0.1), estimated_pose=(0.603, 0.0, 0.1),
                        misalignment=(0.003, 0.0, 0.0), wrench=(1.0, -2.0, 30.0, 0.1, 0.2, 0.0),
                        series_time=[0.0, 0.02], series_wrench=[[0.0] * 6, [1.0] * 6])
    failed = ProbeResult(status="failed", error="RuntimeError: no contact", screw_pose=(0.6, 0.0, 0.1),
                         estimated_pose=(0.6, 0.0, 0.1), misalignment=(0.0, 0.0, 0.0))
    back = read_probes(write_probes(tmp_path / "figures" / "probes.json", [probe, failed]))
    assert [json.dumps(p.to_dict()) for p in back] == [json.dumps(p.to_dict()) for p in (probe, failed)]  # NaN == NaN here
    assert all(isinstance(getattr(back[0], name), tuple) for name in ("misalignment", "wrench", "scan"))
    assert back[0].series_wrench == probe.series_wrench and all(map(math.isnan, back[0].scan))
    assert not back[1].ok and math.isnan(back[1].peak_force) and back[1].error == failed.error


def test_the_scales_grow_from_demo_to_paper():
    from forcealign.data import preset

    assert scale_names() == ["demo", "small", "paper"]
    samples = {
        name: sum(preset(p, load_scale(name).dataset_scale(p)).sample_count for p in (
            "fixed-xyt-l", "fixed-xyt-s", "unfixed-xy-xyt-l", "unfixed-xy-xyt-s", "unfixed-xyt-xyt-l", "unfixed-xyt-xyt-s"))
        for name in scale_names()
    }
    assert samples["demo"] < 2000 < samples["small"] < 30_000 < samples["paper"]
    assert load_scale("paper").trials == 200 and load_scale("paper").datasets == {}
    with pytest.raises(ValueError, match="unknown reproduce scale"):
        load_scale("huge")


MICRO = ReproduceScale(
    name="micro",
    description="Test scale: a few probes per dataset, 5 epochs, 2 trials per task.",
    datasets={"fixed-xyt-l": 0.08, "fixed-xyt-s": 0.2, "unfixed-xy-xyt-l": 0.1, "unfixed-xy-xyt-s": 0.3,
              "unfixed-xyt-xyt-l": 0.15, "unfixed-xyt-xyt-s": 0.3, "wrench-map-xy": 0.1,
              "scan-coarse": 0.08, "scan-coarse-s": 0.1, "scan-fine": 0.08, "scan-fine-s": 0.1},
    epochs={"fixed": 5, "unfixed": 5, "scan": 5},
    ensemble=2,
    trials=2,
    xy_study=XyStudyScale(dataset="unfixed-xy-xyt-l", study=XyStudyConfig(
        sizes=(10, "all"), ablation_size="all", ablations={"wrench only": ("wrench",)}, trials=2, ceiling_ks=(1, 2),
        fastening=FasteningConfig(max_attempts=2))),
    scan_turn=ScanTurnScale(ablation_trials=1),
    robustness=RobustnessScale(trials=1),
    overrides=("probe.descent_duration=1.0", "probe.settle_duration=0.5"),
)


@pytest.mark.slow
def test_micro_reproduction_writes_the_report_and_resumes(tmp_path):
    from forcealign.pipeline.reproduce import run
    from forcealign.reports.reproduction_report import write_report

    out = tmp_path / "report"
    first = run(scale=MICRO, out=out, workers=2, progress=False, log=None)
    assert not (out / "report.md").exists()  # the pipeline writes data; the report is drawn from its record
    for name in ("figure2.json", "figure3.json", "scans.json"):
        assert (out / "figures" / name).is_file(), name
    assert len(first.figures.sweep) == 11 and len(first.figures.scans) == 4 and set(first.figures.loss_curves) == {"fixed", "xy", "xyt"}
    assert first.study_wrench_map is not None and len(first.study_wrench_map.wrench) == first.study.ceiling.samples
    assert write_report(first) == (out / "report.md", out / "report.html")
    figures = ("figure2", "figure3", "figure4", "scans", "offsets_by_descents", "descents", "learning_curve", "wrench_map",
               "wrench_sweeps")
    for name in figures:
        assert_figure(out / "figures" / f"{name}.png")
    markdown = (out / "report.md").read_text()
    for text in ("Table I", "Table II", "Table III", "97.5 %", "1.02", "2.64e-06", "drake", "torch",
                 "forcealign evaluate --model", "The x-y row, taken apart", "Input ablation", "one settled wrench",
                 "| scan and turn |", "forcealign evaluate --strategy scan-turn", "what each ingredient buys",
                 "| no-turn |", "scan-coarse-s", "Robustness: a perturbed cell", "| realistic-cell | realistic | paper | 1 |",
                 "| realistic-cell | realistic | scan-turn | 1 |", "forcealign robustness --out"):
        assert text in markdown, text
    assert [(row.perturbation, row.method) for row in first.robustness] == [("realistic-cell", "paper"), ("realistic-cell", "scan-turn")]
    table_iii = [line for line in markdown.splitlines() if line.startswith("| Unfixed (X-Y-theta) |")]
    # Table III's two rows, then the ablation's four (the full strategy, the paper's method and two variants)
    assert [line.split("|")[2].strip() for line in table_iii] == [
        "the paper's", "scan and turn", "scan and turn", "the paper's method", "coarse-only", "no-turn"]
    page = (out / "report.html").read_text()
    # Figures 2-4, the scan, offsets and descents figures, the learning curve, the wrench map and sweeps
    assert page.count("data:image/png;base64,") == len(figures) == markdown.count("![")
    assert {r.method for r in first.recordings} == {"paper", "scan-turn"}
    assert all(r.path.is_file() and "<html" in r.path.read_text()[:2000].lower() for r in first.recordings)
    assert all(r.replayed.success == r.evaluated.success for r in first.recordings)

    second = run(scale=MICRO, out=out, workers=2, progress=False, log=None)
    stages = json.loads((out / STATE_FILE).read_text())["stages"]
    assert all(stages[name]["reused"] for name in stages if name.split()[0] in ("collect", "train", "evaluate", "robustness"))
    assert stages["figures 2-3"]["reused"] and stages["scan figure"]["reused"]  # the figures' probes, read back
    assert second.methods == first.methods and second.ablation == first.ablation
    assert second.figures.probe.wrench == first.figures.probe.wrench
    write_report(second)
    assert (out / "report.md").read_text().split("## Compute time per stage")[0] == markdown.split("## Compute time per stage")[0]
