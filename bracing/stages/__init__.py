"""The stages one run goes through, in order; each takes what the stages before it made and
hands its own result down (the data of a run flows one way, :class:`bracing.simulation.Simulation`
only composes them):

1. :mod:`~bracing.stages.robot`: the URDF parsed (once per process for a study:
   :func:`~bracing.stages.robot.cached_robot`) and the run's own robot, its payload and motor
   armature as values.
2. :mod:`~bracing.stages.checks`: the feasibility checks, each a one-line error naming the
   field (per-joint lists, drive limits, brace surfaces, the circle's reach, the brace at t = 0).
3. :mod:`~bracing.stages.pose`: the initial pose theta(0), given or by inverse kinematics.
4. :mod:`~bracing.stages.setup`: the three above composed into one :class:`RunSetup`.
5. :mod:`~bracing.stages.tables`: the placement tables of the online braces (a brace map file
   or the scenario's targets per payload).
6. :mod:`~bracing.stages.assemble`: the :class:`bracing.problem.Problem` the engines solve.
7. :mod:`~bracing.stages.outcome`: the engine's samples made a
   :class:`bracing.result.SimulationResult`, with the limit policy (report, stop, saturate).
"""
