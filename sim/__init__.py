"""Simulation for the formation planner (docs/model.md section 7). It imports the planner core only.

* :mod:`sim.integrator`: closed-loop validation of a plan (double integrators tracking the
  waypoints, dense continuous-time checks of the reference and the tracked trajectory);
* :mod:`sim.particles`: a small Traer-Physics-like particle engine;
* :mod:`sim.scenes`: the paper's section VI study (tunnel, funnel, methods 1 and 2), one scene
  kind per module, the methods' legs planned and certified by the product itself;
* :mod:`sim.fig5`: the Figure 5 timing study (plan makespan and simulated time);
* :mod:`sim.plotting`: PNG/GIF output (the only module that imports matplotlib).

The ``formation simulate`` and ``formation study`` commands call these. Importing the package
imports none of them.
"""
