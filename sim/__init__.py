"""Simulation for the formation planner (MODEL.md section 7).

* :mod:`sim.integrator`: closed-loop validation of a plan (double integrators tracking the
  waypoints, dense continuous-time checks of the reference and the tracked trajectory);
* :mod:`sim.particles`: a small Traer-Physics-like particle engine;
* :mod:`sim.scenes`: the paper's section VI study (tunnel, funnel, methods 1 and 2);
* :mod:`sim.fig5`: the Figure 5 timing study;
* :mod:`sim.plotting`: PNG/GIF output (the only module that imports matplotlib);
* :mod:`api.cli.sim`: the ``simulate``, ``study`` and ``validate`` subcommands.

Importing the package imports none of them.
"""
