"""The units of every quantity the package writes, as CF attributes.

The model is dimensionless: a = 2, b = 0.5, k_b = 1 and the particle mass m = 1 fix the units
(`warpvdw.engine.physics`; Nugent and Posch 2000), so every number in a dataset is a pure
number and its CF ``units`` is "1", UDUNITS' dimensionless unit. What the number measures is
said by a second attribute, ``reduced_units``: its dimension in the model's units, with d the
spatial dimension (``"mass / length^d"`` for a density). A variable that is a count, a ratio
or a fraction has ``units`` "1" and no ``reduced_units``.
"""

#: The unit system, for the datasets' global ``comment``.
SYSTEM = ("reduced units of the van der Waals model (a = 2, b = 0.5, k_b = 1, particle mass "
          "m = 1): every quantity is dimensionless, so its CF units are \"1\"; its attribute "
          "reduced_units gives its dimension in the model's units (d: spatial dimension)")


def reduced(quantity: str) -> dict[str, str]:
    """CF attributes of a quantity of dimension ``quantity`` in the reduced units:
    ``{"units": "1", "reduced_units": quantity}``."""
    return {"units": "1", "reduced_units": quantity}


#: A count, a ratio, a fraction, an index.
DIMENSIONLESS = {"units": "1"}
#: k_b T is an energy; with k_b = 1 the number is the same.
TEMPERATURE = reduced("energy / k_b")
DENSITY = reduced("mass / length^d")
INVERSE_DENSITY = reduced("length^d / mass")
LENGTH = reduced("length")
TIME = reduced("time")
ENERGY = reduced("energy")
PRESSURE = reduced("energy / length^d")
SURFACE_TENSION = reduced("energy / length^(d-1)")
LINE_TENSION_2D = reduced("energy / length")
#: M of the capillary tensor (eq. 3): M (grad rho)^2 is a pressure.
GRADIENT_COEFFICIENT = reduced("energy length^(d+2) / mass^2")

#: The attributes that carry a variable's unit (what derived quantities copy).
UNIT_KEYS = ("units", "reduced_units")


def unit_attrs(attrs: dict, default: dict | None = None) -> dict:
    """The unit attributes (`UNIT_KEYS`) of a variable's ``attrs``, or ``default`` (a copy)
    when it has no ``units``."""
    if "units" not in attrs:
        return dict(default or {})
    return {k: attrs[k] for k in UNIT_KEYS if k in attrs}
