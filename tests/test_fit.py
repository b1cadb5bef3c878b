"""``forcealign fit``: a fastener's scan-and-turn models from one command, and the fastener presets."""

from __future__ import annotations

import json
import math

import pytest

from forcealign.pipeline.fasteners import fastener_overrides, fastener_presets, load_fastener
from forcealign.scenario import FastenerConfig, ScenarioConfig, apply_overrides, load_scenario

ISO_4017 = {"M8": (0.013, 0.0053), "M10": (0.016, 0.0064), "M12": (0.018, 0.0075)}  # s, k (m)


def test_the_iso_presets_carry_the_standards_heads_in_sockets_that_fit_them():
    presets = fastener_presets()
    assert presets["paper-9/16"].fastener == FastenerConfig()
    for name, (across_flats, height) in ISO_4017.items():
        fastener = load_fastener(name).fastener
        assert (fastener.head_across_flats, fastener.head_height) == (across_flats, height)
        assert 0.0 < fastener.clearance <= 0.0015 + 1e-12 and fastener.socket_depth < fastener.head_height
        # The overrides give a scenario exactly this fastener.
        assert apply_overrides(ScenarioConfig(), fastener_overrides(fastener)).fastener == fastener
    with pytest.raises(ValueError, match="unknown fastener 'M9'; the fasteners are: paper-9/16, paper-9/16-standard, "
                       "paper-9/16-standard-sharp, M8, M10, M12"):
        load_fastener("M9")


def test_the_standard_sockets_are_tight_and_differ_only_in_their_chamfer():
    standard, sharp = (load_fastener(name).fastener for name in ("paper-9/16-standard", "paper-9/16-standard-sharp"))
    assert 0.0 < standard.clearance < 0.00035 and standard.socket_chamfer > 0.0 and sharp.socket_chamfer == 0.0
    assert standard.model_copy(update={"socket_chamfer": 0.0}) == sharp
    # A chamfered socket runs at the scan scenario's 10 ms, and the 20 ms default refuses it.
    assert load_scenario("scan", fastener_overrides(standard)).fastener == standard
    with pytest.raises(ValueError, match="too long for a chamfered socket"):
        apply_overrides(ScenarioConfig(), fastener_overrides(standard))


@pytest.mark.slow
def test_fit_collects_trains_checks_resumes_and_its_models_refuse_another_fastener(tmp_path):
    """About a minute: 4 + 4 scans of an M10 head, five epochs, one check trial."""
    from forcealign.fasten import registry
    from forcealign.pipeline.fasteners import FitConfig
    from forcealign.pipeline.fit import CARD_FILE, read_card, run

    config = FitConfig(fastener_name="M10", fastener=load_fastener("M10").fastener, scale=0.04, epochs=5, ensemble=1, check_trials=1)
    card = run(config=config, out=tmp_path, workers=1, progress=False)
    assert card.datasets == {"scan-coarse": 4, "scan-fine": 4}
    assert card.check is not None and card.check.trials == 1 and 0.0 <= card.check.success_rate <= 1.0
    assert read_card(tmp_path) == card and json.loads((tmp_path / CARD_FILE).read_text())["format"] == "forcealign.fastener-fit"
    assert "fitted for M10: head 16 mm across flats, 6.4 mm high" in card.describe()
    # The models learned the M10's scans: a scan-turn method built on them runs the M10 and nothing else.
    method = registry.method("scan-turn", tmp_path / "scan-coarse", tmp_path / "scan-fine")
    assert method.scenario.fastener == config.fastener and method.scenario.perturbation.nominal
    with pytest.raises(ValueError, match=r"fitted for fastener\.head_across_flats = 0\.016, not 0\.0143"):
        registry.method("scan-turn", tmp_path / "scan-coarse", tmp_path / "scan-fine", scenario_overrides=fastener_overrides(FastenerConfig()))
    # A rerun finds every stage done: nothing collected or trained again, the same card.
    stages = json.loads((tmp_path / "fit-stages.json").read_text())["stages"]
    again = run(config=config, out=tmp_path, workers=1, progress=False)
    rerun = json.loads((tmp_path / "fit-stages.json").read_text())["stages"]
    assert again.datasets == card.datasets and again.models == card.models
    assert all(rerun[name]["reused"] for name in ("collect scan-coarse", "collect scan-fine", "train scan-coarse", "train scan-fine"))
    assert all(math.isclose(rerun[name]["seconds"], stages[name]["seconds"]) for name in rerun)
