"""State layouts (docs/algorithm.md §0.1): offsets, sizes, and no indexing of absent blocks."""
import dataclasses

import numpy as np
import pytest

from insfusion.params import FilterParams
from insfusion.reference import Layout as LayoutFromPackage, layout_of as layout_of_from_package
from insfusion.reference.layout import (ALL_LAYOUTS, BASE_BLOCKS, EXTRA_BLOCKS, LAYOUT_15,
                                        AbsentBlockError, Layout, layout_of)

FLAGS = ("mag_bias_states", "field_error_states", "scale_factor_states")


def layout_id(layout):
    return "+".join(layout.extra_blocks) or "15"


def test_the_eight_layouts_are_distinct_and_all_present():
    assert len(ALL_LAYOUTS) == 8 == len(set(ALL_LAYOUTS))
    assert ALL_LAYOUTS[0] == LAYOUT_15 == Layout()
    assert LayoutFromPackage is Layout and layout_of_from_package is layout_of


@pytest.mark.parametrize("flags, offsets, n", [
    # §0.1 sizes and the examples it gives
    ((False, False, False), {}, 15),
    ((True, False, False), {"mag_bias": 15}, 18),
    ((False, True, False), {"field_error": 15}, 18),
    ((False, False, True), {"gyro_scale": 15, "accel_scale": 18}, 21),
    ((True, True, False), {"mag_bias": 15, "field_error": 18}, 21),
    ((True, False, True), {"mag_bias": 15, "gyro_scale": 18, "accel_scale": 21}, 24),
    ((False, True, True), {"field_error": 15, "gyro_scale": 18, "accel_scale": 21}, 24),
    ((True, True, True), {"mag_bias": 15, "field_error": 18, "gyro_scale": 21,
                          "accel_scale": 24}, 27),
])
def test_offsets_follow_section_0_1(flags, offsets, n):
    layout = layout_of(FilterParams(**dict(zip(FLAGS, flags))))
    assert layout == Layout(*flags)
    assert layout.n == n and layout.n_noises == n - 3 and layout.n_extra == n - 15
    for k, name in enumerate(BASE_BLOCKS):
        assert layout.offset(name) == 3 * k and getattr(layout, f"k_{name}") == 3 * k
    assert (layout.k_pos, layout.k_vel, layout.k_att, layout.k_gyro_bias,
            layout.k_accel_bias) == (0, 3, 6, 9, 12)
    for name in EXTRA_BLOCKS:
        assert layout.has(name) is (name in offsets)
        if name in offsets:
            assert layout.offset(name) == offsets[name] == getattr(layout, f"k_{name}")
            assert layout[name] == slice(offsets[name], offsets[name] + 3)
    assert layout.extra_blocks == tuple(sorted(offsets, key=offsets.get))
    assert layout.blocks == BASE_BLOCKS + layout.extra_blocks


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_blocks_tile_the_state_and_the_noise(layout):
    """Every index 0..n-1 belongs to exactly one block; every noise index 0..n-4 to one noise;
    an optional block's driving noise sits 3 below it (§4)."""
    covered = np.zeros(layout.n, dtype=int)
    for name in layout.blocks:
        covered[layout[name]] += 1
    np.testing.assert_array_equal(covered, 1)
    noise_covered = np.zeros(layout.n_noises, dtype=int)
    for name in ("gyro", "accel", "gyro_bias", "accel_bias") + layout.extra_blocks:
        noise_covered[layout.noise_slice(name)] += 1
    np.testing.assert_array_equal(noise_covered, 1)
    for name in layout.extra_blocks:
        assert layout.noise_slice(name).start == layout.offset(name) - 3


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_absent_blocks_cannot_be_indexed(layout):
    for name in EXTRA_BLOCKS:
        if layout.has(name):
            continue
        with pytest.raises(AbsentBlockError):
            layout[name]
        with pytest.raises(AbsentBlockError):
            layout.offset(name)
        with pytest.raises(AbsentBlockError):
            getattr(layout, f"k_{name}")
        with pytest.raises(AbsentBlockError):
            layout.noise_slice(name)
        with pytest.raises(KeyError):           # AbsentBlockError is a KeyError ...
            layout[name]
        assert not hasattr(layout, f"k_{name}")  # ... and an AttributeError


def test_unknown_names_and_immutability():
    with pytest.raises(ValueError):
        LAYOUT_15["gyro"]                       # a noise, not a block
    with pytest.raises(ValueError):
        LAYOUT_15.has("scale")
    with pytest.raises(ValueError):
        LAYOUT_15.noise_slice("mag")
    with pytest.raises(dataclasses.FrozenInstanceError):
        LAYOUT_15.mag_bias_states = True
    with pytest.raises(dataclasses.FrozenInstanceError):
        LAYOUT_15.n = 18
