"""Controllers of the eye: the paper's optimal-control baselines and the RL agents.

Every controller is a :class:`eye_gym.agents.base.SaccadePolicy`: it plans when an episode starts
(from ``env.unwrapped``: start state, goal, pretension, plant, cost, control period) and then acts
per step with normalised actions, so the evaluation runs all of them through the same env.
"""
