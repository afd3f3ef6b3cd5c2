"""Flying plans on a quadrotor model: every robot's smooth trajectory through rotorpy's
vehicle and controller (the optional extra ``flight``, imported only when a plan is flown),
and a report of what the flown vehicles did (:mod:`sim.flight.fly`), with the safety margin a
plan needs for them (:mod:`sim.flight.report`). Imports ``planner/`` only."""

from sim.flight.fly import DEFAULT_ALTITUDE, FLIGHT_DT, SETTLE_S, fly
from sim.flight.report import GOAL_TOL, FlightReport, RobotFlight, recommended_margin
from sim.flight.vehicles import INSTALL_HINT, VEHICLES, register_vehicle, vehicle_params

__all__ = [
    "DEFAULT_ALTITUDE",
    "FLIGHT_DT",
    "GOAL_TOL",
    "INSTALL_HINT",
    "SETTLE_S",
    "VEHICLES",
    "FlightReport",
    "RobotFlight",
    "fly",
    "recommended_margin",
    "register_vehicle",
    "vehicle_params",
]
