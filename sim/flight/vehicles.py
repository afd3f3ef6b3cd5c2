"""The vehicles a plan can be flown on: a name -> rotorpy's parameter set for it.

rotorpy (the optional extra ``flight``) is imported only when a vehicle is asked for, so the
rest of the product runs without it; asking without it raises
:class:`~planner.errors.UnavailableError` saying how to install it. A new vehicle is one
function with :func:`register_vehicle` here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from planner.errors import InvalidInputError, UnavailableError

#: How to get rotorpy, in every message that needs it.
INSTALL_HINT = "pip install -e '.[flight]'"

VehicleParams = Callable[[], dict[str, Any]]
VEHICLES: dict[str, VehicleParams] = {}


def register_vehicle(name: str) -> Callable[[VehicleParams], VehicleParams]:
    """Register a function returning rotorpy's ``quad_params`` dict for vehicle ``name``."""

    def add(params: VehicleParams) -> VehicleParams:
        VEHICLES[name] = params
        return params

    return add


def require_rotorpy() -> None:
    """Raise UnavailableError (with :data:`INSTALL_HINT`) unless rotorpy can be imported."""
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        raise UnavailableError(
            f"flying a plan needs rotorpy, which is not installed: {INSTALL_HINT}"
        ) from None


@register_vehicle("crazyflie")
def crazyflie() -> dict[str, Any]:
    """rotorpy's Crazyflie 2.x (``rotorpy.vehicles.crazyflie_params``): 30 g, 4.3 cm arms,
    rotors up to 2500 rad/s with a 72 ms motor time constant."""
    require_rotorpy()
    from rotorpy.vehicles.crazyflie_params import quad_params

    return dict(quad_params)


def vehicle_params(name: str) -> dict[str, Any]:
    """rotorpy's parameters of vehicle ``name``; InvalidInputError (``vehicle``) if unknown."""
    if name not in VEHICLES:
        raise InvalidInputError("vehicle", f"unknown vehicle {name!r}; one of {sorted(VEHICLES)}")
    return VEHICLES[name]()
