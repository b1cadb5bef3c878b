"""Feature gathering and encoding: datasets and plain mappings, orientation encodings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcealign.learn.errors import SchemaMismatchError
from forcealign.learn.features import InputEncoder, gather, tool_yaw


def tool_down_quaternion(yaw: np.ndarray) -> np.ndarray:
    """wxyz of Rz(yaw) Rx(pi): the probe's tip frame, bit pointing down."""
    return np.stack([np.zeros_like(yaw), np.cos(yaw / 2), np.sin(yaw / 2), np.zeros_like(yaw)], axis=-1)


class FakeDataset:
    """The forcealign.data.Dataset protocol: arrays(names, only_ok) and info."""

    def __init__(self, arrays):
        self._arrays = arrays
        self.calls = []

    def arrays(self, names, only_ok=True):
        self.calls.append((list(names), only_ok))
        return {name: self._arrays[name] for name in names}


def test_tool_yaw_recovers_the_heading():
    yaw = np.linspace(-1.0, 1.0, 9)
    np.testing.assert_allclose(tool_yaw(tool_down_quaternion(yaw)), yaw, atol=1e-12)


def test_quaternion_encoding_undoes_sign_flips():
    # The recorder keeps w >= 0; with w ~ 0 for a tool pointing down, equal
    # orientations arrive with opposite signs.
    yaw = np.linspace(-0.3, 0.3, 7)
    q = tool_down_quaternion(yaw) + np.array([1e-4, 0, 0, 0])
    flipped = q * np.array([1, -1, 1, -1, 1, -1, 1])[:, None]
    encoder = InputEncoder.fit(["tip_quaternion"], "quaternion", {"tip_quaternion": flipped})
    encoded = encoder.encode({"tip_quaternion": flipped})
    np.testing.assert_allclose(encoded, q)  # all in the hemisphere of the mean orientation, x = cos(yaw/2) > 0


@pytest.mark.parametrize(("encoding", "columns"), [("yaw", 1), ("yaw_sincos", 2), ("quaternion", 4)])
def test_orientation_encodings_widths_and_names(encoding, columns):
    q = tool_down_quaternion(np.array([0.1, -0.2]))
    encoder = InputEncoder.fit(["wrench", "tip_quaternion"], encoding, {"tip_quaternion": q})
    encoded = encoder.encode({"wrench": np.zeros((2, 6)), "tip_quaternion": q})
    assert encoded.shape == (2, 6 + columns)
    assert len(encoder.columns) == 6 + columns and encoder.columns[0] == "wrench.fx"
    if encoding == "yaw":
        np.testing.assert_allclose(encoded[:, -1], [0.1, -0.2], atol=1e-12)
    single = encoder.encode({"wrench": np.zeros(6), "tip_quaternion": q[0]})
    np.testing.assert_array_equal(single, encoded[0])
    assert InputEncoder.from_dict(encoder.to_dict()) == encoder


def test_gather_reads_a_dataset_with_only_ok_and_a_mapping_with_nan_rows_dropped():
    arrays = {"wrench": np.ones((4, 6)), "misalignment": np.zeros((4, 3))}
    dataset = FakeDataset(arrays)
    gathered, dropped = gather(dataset, ["wrench", "misalignment"])
    assert dataset.calls == [(["wrench", "misalignment"], True)] and dropped == 0
    arrays["wrench"][1, 2] = math.nan
    gathered, dropped = gather(arrays, ["wrench", "misalignment"])
    assert dropped == 1 and gathered["wrench"].shape == (3, 6) and gathered["misalignment"].shape == (3, 3)


def test_gather_names_what_is_missing_or_misshapen():
    with pytest.raises(SchemaMismatchError) as info:
        gather({"wrench": np.ones((4, 5))}, ["wrench", "q"])
    assert info.value.differences == ["wrench: shape (4, 5), expected (N, 6)", "q: missing"]
    with pytest.raises(SchemaMismatchError, match="row counts differ"):
        gather({"wrench": np.ones((4, 6)), "q": np.ones((3, 7))}, ["wrench", "q"])


def test_encoder_check_names_the_width_it_expects():
    encoder = InputEncoder(("q",), "quaternion")
    with pytest.raises(SchemaMismatchError, match=r"q: width 6, model expects 7 \(q1, q2"):
        encoder.encode({"q": np.zeros(6)})
