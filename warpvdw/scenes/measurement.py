"""`Measurement`: per-replica values an observer adds to a run's dataset."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Measurement:
    """Per-replica values an observer adds to the dataset.

    Attributes:
        values: (R, *extra) array, replicas in batch order.
        extra_dims: names of the trailing dimensions.
        coords: coordinate values of the trailing dimensions, by name.
        attrs: CF attributes (units, long_name); where empty, `warpvdw.schema.ATTRS` names them.
    """

    values: np.ndarray
    extra_dims: tuple = ()
    coords: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)
