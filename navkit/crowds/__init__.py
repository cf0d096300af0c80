"""Reactive crowd models for pedestrians.

* :mod:`navkit.crowds.orca`: ``OrcaAgents``, optimal reciprocal collision avoidance
  (van den Berg et al. 2011, following the RVO2 reference library), registered as the
  agent model ``"orca"``.
* :mod:`navkit.crowds.social_force`: ``SocialForceAgents``, the social force model
  (Helbing and Molnar 1995; Moussaid et al. 2009 interaction), registered as
  ``"social_force"``.
* :mod:`navkit.crowds.spawn`: non-overlapping starts and goals for pedestrians.

Both models are :class:`navkit.agents.AgentGroup` subclasses and take their parameters as
an optional ``params`` keyword (a mapping checked by :func:`navkit.config.from_mapping`,
or the model's frozen ``Params`` dataclass). The submodules are imported lazily by
``navkit.agents.make_agent_groups``.
"""
