"""Dataset specs, presets and their errors (no simulation)."""

from __future__ import annotations

import math

import pytest

from forcealign.data import DatasetSpec, SpecError, list_presets, load_spec, preset, preset_names
from forcealign.data.spec import parse_spec

TABLE_I = {
    "fixed-xyt-l": 68_921,
    "fixed-xyt-s": 1_331,
    "unfixed-xy-xyt-l": 750_141,
    "unfixed-xy-xyt-s": 2_000,
    "unfixed-xyt-xyt-l": 270_000,
    "unfixed-xyt-xyt-s": 729,
}


def test_table_i_presets_have_the_documented_counts():
    assert set(TABLE_I) <= set(preset_names())
    for name, samples in TABLE_I.items():
        spec = preset(name)
        assert spec.name == name
        assert spec.sample_count == samples
        # Large sets are grids, small sets random (paper III-A).
        assert spec.sampling == ("grid" if name.endswith("-l") else "random")


def test_preset_kinds_follow_their_names():
    assert preset("fixed-xyt-l").screw_poses.kind == "fixed"
    assert preset("unfixed-xy-xyt-s").screw_poses.counts == (4, 4, 1)
    assert preset("unfixed-xyt-xyt-l").screw_poses.counts == (5, 4, 4)
    spec = preset("fixed-xyt-s")
    assert spec.misalignments.dx_range == (-0.015, 0.015)
    assert spec.misalignments.dtheta_range == pytest.approx((-math.pi / 6, math.pi / 6))


def test_scale_shrinks_every_varied_axis():
    spec = preset("fixed-xyt-s", scale=0.5)
    assert spec.misalignments.counts == (6, 6, 6)  # 5.5 rounds up, not to even
    assert spec.sample_count == 216
    assert spec.name == "fixed-xyt-s@0.5"
    scaled = preset("unfixed-xyt-xyt-l", scale=0.2)
    assert scaled.screw_poses.counts == (1, 1, 1) and scaled.misalignments.counts == (3, 3, 3)
    assert preset("fixed-xyt-l", scale=1.0) == preset("fixed-xyt-l")


@pytest.mark.parametrize("scale", [0.0, -0.5, 1.5])
def test_scale_out_of_range_is_refused(scale):
    with pytest.raises(SpecError, match=r"scale = .* must be in \(0, 1\]"):
        preset("fixed-xyt-s", scale=scale)


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(SpecError, match="unknown dataset preset 'fixed-xyz'.*fixed-xyt-l"):
        preset("fixed-xyz")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"misalignments": {"dx_range": [-0.1, 0.1]}}, r"misalignments.dx_range.*within \[-0.05, 0.05\] m"),
        ({"misalignments": {"dtheta_range": [0.2, -0.2]}}, r"misalignments.dtheta_range.*low must not exceed high"),
        ({"screw_poses": {"x_range": [-0.06, 0.0]}}, r"screw_poses.x_range.*within \[-0.05, 0.05\] m"),
        ({"screw_poses": {"kind": "xy", "counts": [3, 3, 2]}}, r"kind 'xy' keeps the screw theta fixed"),
        ({"screw_poses": {"kind": "fixed", "counts": [2, 1, 1]}}, r"kind 'fixed' keeps the screw x fixed"),
        ({"misalignments": {"counts": [0, 1, 1]}}, r"misalignments.counts.*each count must be an integer in \[1, 1000\]"),
        ({"sampling": "sobol"}, r"sampling: Input should be 'grid' or 'random'"),
        ({"misalignment": {}}, r"misalignment: Extra inputs are not permitted"),
        ({"seed": -1}, r"seed: Input should be greater than or equal to 0"),
    ],
)
def test_bad_specs_name_the_field_and_the_valid_range(data, message):
    with pytest.raises(SpecError, match=message) as caught:
        parse_spec(data, "my-spec.yaml")
    assert str(caught.value).startswith("my-spec.yaml: invalid dataset spec")


def test_custom_spec_from_yaml(tmp_path):
    (tmp_path / "scenario.yaml").write_text("simulation:\n  time_step: 0.005\n")
    path = tmp_path / "spec.yaml"
    path.write_text(
        "name: my-set\nsampling: random\nseed: 5\n"
        "screw_poses: {kind: xy, counts: [2, 3, 1], x_range: [-0.02, 0.02]}\n"
        "misalignments: {counts: [4, 1, 1], dx_range: [-0.01, 0.01]}\n"
        "scenario: scenario.yaml\noverrides: ['probe.settle_duration=1.0']\n"
    )
    spec = load_spec(path)
    assert spec.sample_count == 24 and spec.screw_poses.x_range == (-0.02, 0.02)
    scenario = spec.scenario_config()  # the scenario path is taken from the spec's folder
    assert scenario.simulation.time_step == 0.005 and scenario.probe.settle_duration == 1.0


def test_bad_yaml_and_bad_overrides_are_spec_errors(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text("- just\n- a list\n")
    with pytest.raises(SpecError, match="spec.yaml: a dataset spec file must be a YAML mapping, got list"):
        load_spec(path)
    path.write_text("misalignments: {counts: [4, 1\n")
    with pytest.raises(SpecError, match=r"spec.yaml: not valid YAML \(.* at line 2, column 1\)"):
        load_spec(path)
    spec = DatasetSpec().with_overrides(["simulation.time_step=-1"])
    assert spec.overrides == ("simulation.time_step=-1",)
    with pytest.raises(SpecError, match="time_step"):
        spec.scenario_config()


def test_list_presets_estimates_compute_time_from_a_given_cost():
    summaries = {s.name: s for s in list_presets(sample_cost_s=4.0, workers=2)}
    fixed_s = summaries["fixed-xyt-s"]
    assert fixed_s.samples == 1331 and fixed_s.paper_hours == 0.1
    assert fixed_s.core_seconds == pytest.approx(1331 * 4.0)
    assert fixed_s.wall_seconds == pytest.approx(1331 * 2.0)
    assert all(s.core_seconds is None for s in list_presets())


def test_time_consistent_xy_preset_is_nine_poses_of_the_same_grid():
    # The reading of Table I's x-y row that fits its 11 hours: 3 x 3 screw poses x 21^3.
    literal, timed = preset("unfixed-xy-xyt-l"), preset("unfixed-xy-xyt-l9")
    assert timed.sample_count == 9 * 21**3 == 83_349
    assert timed.screw_poses.kind == literal.screw_poses.kind == "xy"
    assert timed.misalignments == literal.misalignments
    assert timed.sampling == "grid"
