"""The error-state layout: which 3-blocks the filter carries, and where (docs/algorithm.md §0.1).

    always:    pos 0, vel 3, att 6, gyro_bias 9, accel_bias 12
    optional:  mag_bias (mag_bias_states), field_error (field_error_states),
               gyro_scale and accel_scale (scale_factor_states), in this order, each block taking
               the next three indices; n = 15 + 3 (number of optional blocks)
    noise (§4): [gyro, accel, gyro_bias, accel_bias] white inputs, then one driving noise per
               optional block in layout order: n_noises = n - 3, and the optional block at state
               offset k has its driving noise at k - 3.

A block absent from the layout has no index (§0.1), and the layout cannot be indexed past it:
`layout["mag_bias"]`, `layout.offset("mag_bias")` and `layout.k_mag_bias` all raise
AbsentBlockError when there is no magnetometer-bias block (an offset of None would be taken by
NumPy as a new axis, `x[None]`, without complaint). Ask `layout.has(name)` first.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

BLOCK_SIZE = 3
BASE_BLOCKS = ("pos", "vel", "att", "gyro_bias", "accel_bias")           # §0
EXTRA_BLOCKS = ("mag_bias", "field_error", "gyro_scale", "accel_scale")  # §0.1, in layout order
# §4: the white noises of the IMU, then the driving noises of the two IMU biases
BASE_NOISES = ("gyro", "accel", "gyro_bias", "accel_bias")
N_BASE_STATES = BLOCK_SIZE * len(BASE_BLOCKS)


class AbsentBlockError(KeyError, AttributeError):
    """A block the layout does not carry was indexed (§0.1: an absent block has no index).
    A KeyError for `layout[name]`, an AttributeError for `layout.k_name` (so that
    hasattr(layout, "k_mag_bias") says whether the block is there)."""


@dataclass(frozen=True)
class Layout:
    """Offsets of the blocks present, from the three flags of FilterParams (§0.1)."""
    mag_bias_states: bool = False
    field_error_states: bool = False
    scale_factor_states: bool = False

    # derived in __post_init__
    n: int = field(init=False, repr=False, compare=False)
    n_noises: int = field(init=False, repr=False, compare=False)
    blocks: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        present = {"mag_bias": self.mag_bias_states, "field_error": self.field_error_states,
                   "gyro_scale": self.scale_factor_states, "accel_scale": self.scale_factor_states}
        # §0.1: the blocks present follow the five base blocks in this order, 3 indices each
        blocks = BASE_BLOCKS + tuple(name for name in EXTRA_BLOCKS if present[name])
        object.__setattr__(self, "blocks", blocks)
        object.__setattr__(self, "n", BLOCK_SIZE * len(blocks))
        object.__setattr__(self, "n_noises", self.n - BLOCK_SIZE)   # §4: m = n - 3

    # ---- by name ----------------------------------------------------------------------------
    def has(self, name: str) -> bool:
        _check_name(name)
        return name in self.blocks

    def offset(self, name: str) -> int:
        """First index of block `name`; raises AbsentBlockError if the layout has no such block."""
        _check_name(name)
        if name not in self.blocks:
            raise AbsentBlockError(f"block {name!r} is not in this layout "
                                   f"({', '.join(self.blocks)})")
        return BLOCK_SIZE * self.blocks.index(name)

    def __getitem__(self, name: str) -> slice:
        """Slice of block `name` in the error state; raises AbsentBlockError when absent."""
        k = self.offset(name)
        return slice(k, k + BLOCK_SIZE)

    def noise_slice(self, name: str) -> slice:
        """Slice of a noise input in the noise vector of §4: 'gyro', 'accel', 'gyro_bias',
        'accel_bias', or the driving noise of an optional block (by its block name)."""
        if name in BASE_NOISES:
            j = BLOCK_SIZE * BASE_NOISES.index(name)
        elif name in EXTRA_BLOCKS:
            j = self.offset(name) - BLOCK_SIZE
        else:
            raise ValueError(f"unknown noise {name!r}: one of {BASE_NOISES + EXTRA_BLOCKS}")
        return slice(j, j + BLOCK_SIZE)

    @property
    def extra_blocks(self) -> tuple[str, ...]:
        """The optional blocks present, in layout order (the batch output's `extra`, §8)."""
        return self.blocks[len(BASE_BLOCKS):]

    @property
    def n_extra(self) -> int:
        return self.n - N_BASE_STATES

    # ---- offsets by attribute (the names of §0 and §0.1) -----------------------------------
    k_pos = property(lambda self: self.offset("pos"))
    k_vel = property(lambda self: self.offset("vel"))
    k_att = property(lambda self: self.offset("att"))
    k_gyro_bias = property(lambda self: self.offset("gyro_bias"))
    k_accel_bias = property(lambda self: self.offset("accel_bias"))
    k_mag_bias = property(lambda self: self.offset("mag_bias"))
    k_field_error = property(lambda self: self.offset("field_error"))
    k_gyro_scale = property(lambda self: self.offset("gyro_scale"))
    k_accel_scale = property(lambda self: self.offset("accel_scale"))


def _check_name(name: str) -> None:
    if name not in BASE_BLOCKS and name not in EXTRA_BLOCKS:
        raise ValueError(f"unknown block {name!r}: one of {BASE_BLOCKS + EXTRA_BLOCKS}")


def layout_of(params) -> Layout:
    """The layout of a FilterParams (§0.1, §9)."""
    return Layout(mag_bias_states=bool(params.mag_bias_states),
                  field_error_states=bool(params.field_error_states),
                  scale_factor_states=bool(params.scale_factor_states))


LAYOUT_15 = Layout()   # no optional block: the 15-state filter

# Every combination of the three flags (all are valid, §0.1), the 15-state layout first
ALL_LAYOUTS = tuple(Layout(*flags) for flags in product((False, True), repeat=3))
