"""The interface every controller implements, and the two floor baselines."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class ModelEnv:
    """A planner's view of an unwrapped BioEye env in which ``plant`` is a model, not the plant
    the env plays (sim-to-real: the planner believes its model, the robot is what it is).

    A start at rest (every start but a carried ``"chain"`` one, whose state moves) is, in the
    model, at rest under the model's own pretension (Eq. 22 at the start orientation, the env's
    ``pretension_theta`` and ``u_max``): ``u_hold`` is that, as an env of the model plant would
    hold it, so a plan on the view equals the plan on such an env from the same start and goal
    (where the model has no equilibrium there, the env's held command). A carried start keeps
    the env's held command (the last one played, known exactly). Every other attribute is the
    env's own: the measured start state and goal, the cost, the control period,
    ``command_to_action`` (the plan's absolute commands are played as they are),
    ``episode_status`` (plant-mpc re-plans from the env's true state). ``played_plant`` is the
    env's plant (a diagnostic that scores a plan "on the true plant" uses it); ``unwrapped`` is
    the view itself, so that code reading ``env.unwrapped.plant`` plans on the model too.

    Args:
        env: the env (its ``unwrapped`` BioEye env is viewed).
        plant: the model, an :class:`~eye_gym.plant.EyePlant`.
        pretension: the model's :class:`~eye_gym.envs.episode.PretensionCache`.
    """

    def __init__(self, env, plant, pretension) -> None:
        self._env = getattr(env, "unwrapped", env)
        self.plant = plant
        s = self._env.start_state
        self.u_hold = self._env.u_hold
        if not (np.any(s.omega) or np.any(s.tau)):  # at rest: the model's pretension there
            from eye_gym.plant import NoEquilibriumError

            try:
                self.u_hold = pretension(s.quat)
            except NoEquilibriumError:
                pass  # the model has no rest there: plan from the command held

    def __getattr__(self, name: str):
        return getattr(self._env, name)

    @property
    def unwrapped(self) -> ModelEnv:
        return self

    @property
    def played_plant(self):
        """The plant the env plays (the model is ``plant``)."""
        return self._env.plant


def played_plant(env):
    """The plant ``env`` plays: ``env.plant``, or a :class:`ModelEnv`'s ``played_plant``."""
    return env.played_plant if isinstance(env, ModelEnv) else env.plant


class SaccadePolicy(ABC):
    """A controller driven through :class:`eye_gym.envs.BioEyeEnv`.

    ``reset`` is called after ``env.reset`` with the unwrapped env (so a planner can read
    ``env.plant``, ``env.cost``, ``env.control_dt_ms``, ``env.start_state``, ``env.goal_rotvec``,
    ``env.u_hold``) and the first observation; ``act`` returns the next action in [-1, 1]^6.
    Open-loop planners compute their whole command sequence in ``reset`` and convert it with
    ``env.command_to_action``.
    """

    name: str = "policy"
    plans_on_model: bool = False
    """True for the model-based controllers: :meth:`set_model` makes them plan on a model
    other than the env's plant."""
    planning_model = None
    """The :class:`~eye_gym.PlantParams` this policy plans on (None: the env's plant)."""

    @abstractmethod
    def reset(self, env, obs: np.ndarray, info: dict) -> None: ...

    def set_model(self, model) -> None:
        """Plan on ``model`` (a :class:`~eye_gym.PlantParams` or a dict of its fields; None:
        the env's plant) while the env plays its own plant.

        Raises:
            ValueError: a policy with no model (it does not plan), or a bad ``model`` value.
            TypeError: ``model`` of another type, or a dict key that is no field.
        """
        from eye_gym.params import plant_params_arg

        if model is not None and not self.plans_on_model:
            raise ValueError(f"model: policy {self.name!r} plans on no model (only the "
                             f"model-based controllers take one)")
        self.planning_model = plant_params_arg("model", model)
        self._model_plants: dict = {}

    def planning_env(self, env):
        """The env as this policy's planner sees it: ``env`` itself, or with a model a
        :class:`ModelEnv` of ``env.unwrapped`` whose ``plant`` is the model (an
        :class:`~eye_gym.plant.EyePlant` with the env plant's integrator and substeps, and its
        pretensions with the env's ``pretension_theta`` and ``u_max``, made once for each)."""
        if self.planning_model is None:
            return env
        from eye_gym.plant import EyePlant

        base = getattr(env, "unwrapped", env)

        pret = base.rows.pretension
        key = (base.plant.integrator, base.plant.substeps, pret.theta, pret.u_max)
        plants = self.__dict__.setdefault("_model_plants", {})
        if key not in plants:
            from eye_gym.envs.episode import PretensionCache

            plant = EyePlant(self.planning_model, integrator=key[0], substeps=key[1])
            plants[key] = (plant, PretensionCache(plant, pret.theta, pret.u_max))
        return ModelEnv(base, *plants[key])

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray: ...


class OpenLoopPolicy(SaccadePolicy):
    """Plays a planned motor-command sequence (rad, one row per control step); after the plan
    it holds the last command."""

    def __init__(self) -> None:
        self._actions: np.ndarray = np.zeros((1, 6), np.float32)
        self._k = 0
        self.plan_info: dict = {}

    @abstractmethod
    def plan(self, env) -> np.ndarray:
        """Motor commands (n, 6) rad at the env's control period for the current episode."""

    plans_on_model = True

    def reset(self, env, obs, info) -> None:
        commands = np.asarray(self.plan(self.planning_env(env)), float)
        self._actions = np.asarray([env.command_to_action(u) for u in commands], np.float32)
        self._k = 0

    def act(self, obs) -> np.ndarray:
        a = self._actions[min(self._k, len(self._actions) - 1)]
        self._k += 1
        return a


class ZeroPolicy(SaccadePolicy):
    """Floor baseline: action 0 holds the pretension (the eye never moves)."""

    name = "zero"

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return np.zeros(6, np.float32)


class RandomPolicy(SaccadePolicy):
    """Floor baseline: uniform random actions from a seeded generator."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 6).astype(np.float32)


class CallablePolicy(SaccadePolicy):
    """Any callable ``obs -> action`` as a closed-loop :class:`SaccadePolicy`: a policy of
    another library (a CleanRL or TorchRL actor behind a numpy function, a hand-written
    controller) played through the same env and runner as every other policy.

    Args:
        fn: called with each observation (float32, shape (21,): the layout of
            :mod:`eye_gym.envs.layout`); returns the normalised action, 6 numbers in [-1, 1]
            (array-like: numpy, a list, or a CPU tensor without gradient).
        name: the name in the records.

    Raises:
        TypeError: ``fn`` is not callable.
        ValueError: at ``act``, an action that is not 6 numbers.
    """

    def __init__(self, fn, name: str = "policy") -> None:
        if not callable(fn):
            raise TypeError(f"fn must be a callable obs -> action, got {type(fn).__name__}")
        self.fn = fn
        self.name = str(name)

    def reset(self, env, obs, info) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        out = self.fn(np.array(obs, np.float32))
        a = np.asarray(out, np.float32)
        if a.shape != (6,):
            raise ValueError(f"policy {self.name!r} returned an action of shape {a.shape}; "
                             "expected 6 numbers in [-1, 1], shape (6,) (drop a batch axis: "
                             "action[0])")
        return a
