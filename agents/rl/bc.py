"""Behaviour cloning of the optimal controllers into the zoo's PPO: the ``ppo-bc`` agent.

Three steps, each reusing the project's one implementation of what it needs:

1. **Teacher data** (:func:`collect_teacher_data`): the teacher (a policy of
   :func:`eye_gym.agents.registry.make_policy`, e.g. ``linear-qp``) plays saccades through the
   project's episode runner :func:`eye_gym.runner.run_saccade` on a ``BioEyeEnv`` with the
   training env kwargs (ppo.yml: ``start_mode="mixture"``, random starts up to 30 deg, goal
   amplitudes 2-50 deg). Each start and goal is the env's own draw (a ``reset`` without
   options), then replayed explicitly: the start quaternion (with its torsion for a
   ``"continuous"`` start) and the goal. :class:`RecordingPolicy` keeps the observation of
   every ``act`` call; the record gives the actions and the per-step reward terms.
2. **Statistics** (:func:`set_normalization`): VecNormalize's observation statistics from the
   teacher's observations, and its reward statistics as VecNormalize itself would accumulate
   them on the teacher's episodes (the running discounted return, reset at each episode end),
   so that the value targets and the first PPO rollouts share one reward scale.
3. **Cloning** (:func:`clone`): the policy mean regresses on the teacher's actions (MSE, on
   VecNormalize's normalised observations) and the value network on the teacher's
   returns-to-go in VecNormalize's reward scale (normalised and clipped per step exactly as
   ``VecNormalize.normalize_reward`` does, discounted by the model's ``gamma``), so that the
   first PPO updates start from a consistent critic instead of wrecking the cloned actor.

``python train.py bc`` runs the three on the PPO model that rl-baselines3-zoo builds from
``hyperparams/ppo.yml`` and saves a zoo checkpoint pair (``rl_model_0_steps.zip`` +
``rl_model_vecnormalize_0_steps.pkl``) that ``train.py --algo ppo -i`` fine-tunes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eye_gym.agents.base import SaccadePolicy

TEACHERS: tuple[str, ...] = ("linear-qp", "plant-sqp")
"""Teachers :func:`collect_teacher_data` accepts: ``linear-qp`` (~0.03-0.15 s per saccade) and
``plant-sqp`` (the optimum on the true plant, ~1-3 s per saccade: small data sets only)."""


class RecordingPolicy(SaccadePolicy):
    """Plays ``policy`` unchanged and keeps every observation it was asked to act on.

    Args:
        policy: the teacher.
    """

    def __init__(self, policy: SaccadePolicy) -> None:
        self.policy = policy
        self.name = getattr(policy, "name", type(policy).__name__)
        self.observations: list[np.ndarray] = []

    @property
    def plan_info(self) -> dict:
        return getattr(self.policy, "plan_info", {})

    def reset(self, env, obs: np.ndarray, info: dict) -> None:
        self.observations = []
        self.policy.reset(env, obs, info)

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.observations.append(np.array(obs, np.float32))
        return self.policy.act(obs)


@dataclass
class TeacherData:
    """(observation, action, reward) rows of the teacher's episodes, in episode order.

    | field | shape | unit |
    |---|---|---|
    | ``obs`` | (N, 21) float32 | BioEye-v0 observation before each action (raw) |
    | ``actions`` | (N, 6) float32 | normalised action the teacher sent |
    | ``rewards`` | (N,) | the env's reward of that step (sum of the three cost terms) |
    | ``episode`` | (N,) int | episode index of the row |
    | ``J`` | (E,) | exact cost of each episode (``-sum(rewards)``) |
    | ``goal_azel`` / ``start_azel`` | (E, 2) | deg |
    | ``plan_time_s`` | (E,) | s the teacher planned each episode |
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode: np.ndarray
    J: np.ndarray
    goal_azel: np.ndarray
    start_azel: np.ndarray
    plan_time_s: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_episodes(self) -> int:
        return len(self.J)

    def episode_slices(self) -> list[slice]:
        """The row range of each episode."""
        bounds = np.flatnonzero(np.diff(self.episode)) + 1
        edges = [0, *bounds.tolist(), len(self.episode)]
        return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def subset(self, episodes: np.ndarray) -> TeacherData:
        """The rows of the given episode indices (renumbered from 0, in the given order)."""
        sl = self.episode_slices()
        rows = np.concatenate([np.arange(sl[e].start, sl[e].stop) for e in episodes])
        ep = np.concatenate([np.full(sl[e].stop - sl[e].start, i)
                             for i, e in enumerate(episodes)])
        return TeacherData(self.obs[rows], self.actions[rows], self.rewards[rows], ep,
                           self.J[episodes], self.goal_azel[episodes], self.start_azel[episodes],
                           self.plan_time_s[episodes], dict(self.info))

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        np.savez_compressed(path, obs=self.obs, actions=self.actions, rewards=self.rewards,
                            episode=self.episode, J=self.J, goal_azel=self.goal_azel,
                            start_azel=self.start_azel, plan_time_s=self.plan_time_s,
                            info=np.array(repr(self.info)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> TeacherData:
        """Read a file written by :meth:`save`.

        Raises:
            ValueError: not such a file.
        """
        import ast

        try:
            with np.load(path, allow_pickle=False) as z:
                kw = {k: z[k] for k in ("obs", "actions", "rewards", "episode", "J",
                                        "goal_azel", "start_azel", "plan_time_s")}
                info = ast.literal_eval(str(z["info"]))
        except (OSError, KeyError, ValueError, SyntaxError) as e:
            raise ValueError(f"{path} is not a teacher data file of TeacherData.save: {e}") from e
        return cls(**kw, info=info)


def collect_teacher_data(teacher: str | SaccadePolicy, n_saccades: int, env_kwargs: dict,
                         seed: int = 0,
                         progress: Callable[[int, int, float], None] | None = None
                         ) -> TeacherData:
    """Play ``n_saccades`` of ``teacher`` on the env's own random starts and goals.

    Args:
        teacher: a name of :data:`TEACHERS` (built by ``make_policy``) or a policy.
        n_saccades: number of episodes (>= 1), played one after the other in one env, so a
            ``"continuous"`` start of the mixture begins where the teacher's last saccade ended.
        env_kwargs: :class:`eye_gym.envs.BioEyeEnv` keyword arguments (the training ones).
        seed: seeds the env's generator (starts, goals).
        progress: called as ``progress(done, total, seconds)`` after each episode.

    Returns:
        The :class:`TeacherData`.

    Raises:
        ValueError: an unknown teacher name or ``n_saccades`` < 1.
    """
    from eye_gym import rotations as rot
    from eye_gym.agents.registry import make_policy
    from eye_gym.envs.bioeye import BioEyeEnv
    from eye_gym.runner import run_saccade

    if isinstance(teacher, str):
        if teacher not in TEACHERS:
            raise ValueError(f"teacher must be one of {TEACHERS}, got {teacher!r}")
        teacher = make_policy(teacher)
    if int(n_saccades) < 1:
        raise ValueError(f"n_saccades must be >= 1, got {n_saccades}")
    env = BioEyeEnv(**env_kwargs)
    rec_policy = RecordingPolicy(teacher)
    env.reset(seed=int(seed))
    obs, act, rew, ep, J, goals, starts, plan = [], [], [], [], [], [], [], []
    t0 = time.perf_counter()
    for i in range(int(n_saccades)):
        env.reset()  # the training distribution's draw: start mode, start, goal
        goal = env.goal_azel.copy()
        start = env.start_state.quat.copy()
        rec = run_saccade(env, rec_policy, goal, start, index=i)
        obs.append(np.stack(rec_policy.observations))
        act.append(rec.actions.astype(np.float32))
        rew.append(rec.rewards.sum(axis=1))
        ep.append(np.full(rec.n_steps, i))
        J.append(rec.J)
        goals.append(goal)
        starts.append(np.array(rot.gaze_to_azel(rot.gaze_direction(start)), float))
        plan.append(rec.plan_time_s)
        if progress is not None:
            progress(i + 1, int(n_saccades), time.perf_counter() - t0)
    return TeacherData(np.concatenate(obs), np.concatenate(act), np.concatenate(rew),
                       np.concatenate(ep), np.array(J), np.array(goals), np.array(starts),
                       np.array(plan),
                       {"teacher": rec_policy.name, "n_saccades": int(n_saccades),
                        "seed": int(seed), "env_kwargs": dict(env_kwargs),
                        "seconds": round(time.perf_counter() - t0, 1)})


# --- VecNormalize statistics ------------------------------------------------------------------

def running_returns(data: TeacherData, gamma: float) -> np.ndarray:
    """VecNormalize's running discounted return ``R_t = gamma R_{t-1} + r_t`` (0 before each
    episode's first step) at every row: the quantity its ``ret_rms`` tracks."""
    out = np.empty(len(data.rewards))
    for s in data.episode_slices():
        acc = 0.0
        for t in range(s.start, s.stop):
            acc = gamma * acc + data.rewards[t]
            out[t] = acc
    return out


def set_normalization(vec_normalize, data: TeacherData) -> None:
    """Set ``vec_normalize``'s observation statistics to the teacher's observations and its
    reward statistics to those of its running discounted return on the teacher's episodes
    (SB3's own ``RunningMeanStd.update``, one batch each)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    obs_rms = RunningMeanStd(shape=vec_normalize.observation_space.shape)
    obs_rms.update(np.asarray(data.obs, np.float64))
    ret_rms = RunningMeanStd(shape=())
    ret_rms.update(running_returns(data, vec_normalize.gamma))
    vec_normalize.obs_rms = obs_rms
    vec_normalize.ret_rms = ret_rms


def value_targets(data: TeacherData, vec_normalize, gamma: float) -> np.ndarray:
    """Returns-to-go of the teacher in the reward scale PPO's critic is trained on: each
    reward normalised and clipped by ``vec_normalize.normalize_reward``, discounted by
    ``gamma``, to the episode's end (episodes terminate: no bootstrap)."""
    r = vec_normalize.normalize_reward(np.asarray(data.rewards, np.float64)).astype(np.float64)
    out = np.empty(len(r))
    for s in data.episode_slices():
        acc = 0.0
        for t in range(s.stop - 1, s.start - 1, -1):
            acc = r[t] + gamma * acc
            out[t] = acc
    return out


# --- cloning ----------------------------------------------------------------------------------

def _heads(policy, obs):
    """(mean action, value) of an SB3 ``ActorCriticPolicy`` for normalised observations."""
    features = policy.extract_features(obs)
    if policy.share_features_extractor:
        latent_pi, latent_vf = policy.mlp_extractor(features)
    else:
        pi_f, vf_f = features
        latent_pi = policy.mlp_extractor.forward_actor(pi_f)
        latent_vf = policy.mlp_extractor.forward_critic(vf_f)
    return policy.action_net(latent_pi), policy.value_net(latent_vf).flatten()


def action_mse(model, vec_normalize, data: TeacherData) -> float:
    """Mean squared difference between the policy's mean action (clipped to [-1, 1], as
    played) and the teacher's, over the rows of ``data``."""
    import torch

    obs = torch.as_tensor(vec_normalize.normalize_obs(data.obs), dtype=torch.float32)
    with torch.no_grad():
        mean, _ = _heads(model.policy, obs)
    a = np.clip(mean.numpy(), -1.0, 1.0)
    return float(np.mean((a - data.actions) ** 2))


@dataclass
class CloneResult:
    """What :func:`clone` measured: per epoch ``train_action_mse``, ``val_action_mse``,
    ``train_value_mse``, ``val_value_mse`` (lists), the value targets' variance
    ``value_target_var`` and the wall time ``seconds``."""

    history: dict[str, list[float]]
    value_target_var: float
    seconds: float

    def to_dict(self) -> dict:
        return {"history": self.history, "value_target_var": self.value_target_var,
                "seconds": round(self.seconds, 1)}


def clone(model, data: TeacherData, *, epochs: int = 30, batch_size: int = 1024,
          learning_rate: float = 1e-3, value_coef: float = 1.0, val_fraction: float = 0.1,
          seed: int = 0,
          progress: Callable[[int, dict[str, float]], None] | None = None) -> CloneResult:
    """Behaviour cloning of ``data`` into a PPO ``model`` trained with VecNormalize.

    Sets the model's VecNormalize statistics from ``data`` (:func:`set_normalization`), then
    minimises ``MSE(mean action, teacher action) + value_coef * MSE(value, target)`` with Adam
    over the policy's networks (``log_std`` is left as built: PPO's exploration starts where
    the hyperparameters put it), on VecNormalize's normalised observations, with targets from
    :func:`value_targets`. The last ``val_fraction`` of the episodes is held out for the
    validation losses.

    Args:
        model: an SB3 PPO whose env is a ``VecNormalize`` (norm_obs and norm_reward).
        data: the teacher data.
        epochs, batch_size, learning_rate: the regression's optimiser settings (>= 1, >= 1,
            > 0).
        value_coef: weight of the value loss (>= 0).
        val_fraction: fraction of episodes held out, in [0, 1).
        seed: shuffling seed.
        progress: called after each epoch as ``progress(epoch, losses)``.

    Raises:
        ValueError: a bad setting, or a model without VecNormalize.
    """
    import torch

    if int(epochs) < 1 or int(batch_size) < 1:
        raise ValueError(f"epochs and batch_size must be >= 1, got {epochs}, {batch_size}")
    if not (np.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
    if not (np.isfinite(value_coef) and value_coef >= 0):
        raise ValueError(f"value_coef must be >= 0, got {value_coef}")
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    vn = model.get_vec_normalize_env()
    if vn is None or not (vn.norm_obs and vn.norm_reward):
        raise ValueError("clone needs a PPO model trained with VecNormalize(norm_obs=True, "
                         "norm_reward=True) (ppo.yml's normalize)")
    t0 = time.perf_counter()
    set_normalization(vn, data)
    gamma = float(model.gamma)
    n_val = int(round(val_fraction * data.n_episodes))
    n_val = min(n_val, data.n_episodes - 1)
    train = data.subset(np.arange(data.n_episodes - n_val))
    val = data.subset(np.arange(data.n_episodes - n_val, data.n_episodes)) if n_val else None

    def tensors(d: TeacherData):
        return (torch.as_tensor(vn.normalize_obs(d.obs), dtype=torch.float32),
                torch.as_tensor(d.actions, dtype=torch.float32),
                torch.as_tensor(value_targets(d, vn, gamma), dtype=torch.float32))

    x, a, v = tensors(train)
    xv, av, vv = tensors(val) if val is not None else (None, None, None)
    policy = model.policy
    params = [p for n, p in policy.named_parameters() if n != "log_std"]
    opt = torch.optim.Adam(params, lr=float(learning_rate))
    gen = torch.Generator().manual_seed(int(seed))
    hist: dict[str, list[float]] = {k: [] for k in ("train_action_mse", "val_action_mse",
                                                    "train_value_mse", "val_value_mse")}

    def losses(xx, aa, vvv) -> tuple[float, float]:
        with torch.no_grad():
            m, val_pred = _heads(policy, xx)
            return (float(((m.clamp(-1, 1) - aa) ** 2).mean()),
                    float(((val_pred - vvv) ** 2).mean()))

    policy.set_training_mode(True)
    for epoch in range(int(epochs)):
        perm = torch.randperm(len(x), generator=gen)
        for i in range(0, len(x), int(batch_size)):
            idx = perm[i:i + int(batch_size)]
            m, val_pred = _heads(policy, x[idx])
            loss = ((m - a[idx]) ** 2).mean() + value_coef * ((val_pred - v[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        tr = losses(x, a, v)
        va = losses(xv, av, vv) if xv is not None else (float("nan"), float("nan"))
        for k, val_ in zip(hist, (tr[0], va[0], tr[1], va[1]), strict=True):
            hist[k].append(val_)
        if progress is not None:
            progress(epoch + 1, {k: h[-1] for k, h in hist.items()})
    policy.set_training_mode(False)
    return CloneResult(hist, float(v.var()), time.perf_counter() - t0)


# --- scores -----------------------------------------------------------------------------------

SCORE_GROUPS: tuple[tuple[str, str], ...] = (("paper", "zero"), ("paper", "continuous"),
                                             ("heldout", "zero"), ("heldout", "continuous"))
"""The (saccade set, sequence) groups of the ppo-bc comparison."""


def score(policy, groups: tuple[tuple[str, str], ...] = SCORE_GROUPS,
          env_kwargs: dict | None = None) -> dict[str, dict[str, float]]:
    """Mean J and the per-saccade J of ``policy`` on each ``(set, sequence)`` group, played by
    :func:`eye_gym.runner.run_set` on a ``BioEyeEnv(**env_kwargs)`` (default: the
    evaluation's default env). Returns ``{"<set>/<sequence>": {"mean_J": ..., "J": [...],
    "gaze_error_deg": mean, "ended": fraction ended by the 10% rule before T_max,
    "duration_ms": mean saccade end T, "terms": mean weighted cost terms}}``."""
    from eye_gym.envs.bioeye import BioEyeEnv
    from eye_gym.runner import run_set
    from eye_gym.saccade_sets import get_set

    out = {}
    for set_name, sequence in groups:
        env = BioEyeEnv(**(env_kwargs or {}))
        t_max = env.cost.t_max_steps(env.control_dt_ms)
        recs = run_set(env, policy, get_set(set_name), sequence, progress=False)
        J = [r.J for r in recs]
        out[f"{set_name}/{sequence}"] = {
            "mean_J": float(np.mean(J)), "J": J,
            "gaze_error_deg": float(np.mean([r.info.get("gaze_error_deg", np.nan)
                                             for r in recs])),
            "ended": float(np.mean([r.cost["T"] < t_max for r in recs])),
            "duration_ms": float(np.mean([r.cost["T_ms"] for r in recs])),
            "terms": {k: float(np.mean([r.weighted[k] for r in recs]))
                      for k in recs[0].weighted}}
    return out
