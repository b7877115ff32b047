"""The trainer: rl-baselines3-zoo's ``ExperimentManager`` subclassed through its public
methods, and :class:`ZooRun`, the steps of the zoo's ``train()`` with that manager.

The layering is the zoo's own (``rl_zoo3/train.py`` parses the command line and drives an
``ExperimentManager``): ``train.py`` -> :mod:`eye_gym.cli.train` (parses and checks the
command line: the zoo's flags plus ``--n-envs`` and ``--vec-env batched``) -> :class:`ZooRun`
(the zoo's ``train()`` steps: seed, manager, ``setup_experiment``, ``learn``,
``save_trained_model`` or ``hyperparameters_optimization``) -> :class:`BioEyeExperimentManager`.
What the manager adds to the zoo's, each through a public method (``__init__``,
``create_envs``, ``create_callbacks``, ``setup_experiment``):

* run folders claimed atomically: the zoo picks ``<env>_<N>`` (the highest existing N + 1) when
  the manager is built and creates the folder later, so two runs started together into one
  ``-f`` shared a folder; here the folder is created at once with ``mkdir`` (atomic) and the
  next free N taken;
* ``-i`` continues with the trained agent's own VecNormalize statistics
  (:func:`eye_gym.agents.rl.artifacts.vecnormalize_for`: a checkpoint's own, ``best_vecnormalize
  .pkl`` beside ``best_model.zip``, ``vecnormalize.pkl`` beside a shipped ``model.zip``, or the
  zoo's ``<run>/<env>/vecnormalize.pkl``) where the zoo looks only in ``<dir>/<env>/``, and a
  normalising run whose agent has none is an error (:class:`MissingStatsError`) instead of
  fresh statistics; a checkpoint's own replay buffer is loaded with it;
* the run callback knows the run folder whatever the VecEnv (``--vec-env subproc`` included).

Everything else of a run (the exact-cost evaluation, checkpoints with statistics,
``metadata.json``) comes from :class:`eye_gym.agents.rl.callbacks.BioEyeRunCallback`, named in
the hyperparameter files, so ``python -m rl_zoo3.train`` with the same yml and seed trains the
same weights (tests/test_rl.py checks it) and writes the same metadata.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import time
import uuid
from pathlib import Path
from typing import Any

from rl_zoo3.exp_manager import ExperimentManager

from eye_gym.agents.rl.artifacts import (
    checkpoint_steps,
    expected_vecnormalize,
    params_folder,
    replay_buffer_for,
    run_folder_name,
    run_number,
    vecnormalize_for,
)


class MissingStatsError(ValueError):
    """``-i`` names a model whose VecNormalize statistics cannot be found while the run
    normalises observations."""


class BioEyeExperimentManager(ExperimentManager):
    """The zoo's ExperimentManager with the run-folder claim, the ``-i`` statistics and the run
    callback's folder of the module docstring (public methods only: ``__init__``,
    ``create_envs``, ``create_callbacks``, ``setup_experiment``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.trained_stats: Path | None = (
            vecnormalize_for(self.trained_agent, str(self.env_name))
            if self.continue_training else None)
        """The VecNormalize statistics the run starts from (``-i``), or None."""
        if not self.optimize_hyperparameters:
            self._claim_run_folder()

    def _claim_run_folder(self) -> None:
        """Create the run folder now, taking the next free ``<env>_<N>`` (module docstring);
        ``--uuid`` names are unique already."""
        n = run_number(Path(self.save_path).name, str(self.env_name))
        if n is None:
            return
        log_path = Path(self.log_path)
        log_path.mkdir(parents=True, exist_ok=True)
        while True:
            path = log_path / run_folder_name(str(self.env_name), n)
            try:
                path.mkdir()
                break
            except FileExistsError:
                n += 1
        self.save_path = str(path)
        self.params_path = str(params_folder(path, str(self.env_name)))

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False):
        """The zoo's envs; with ``-i``, normalised with the trained agent's own statistics.

        Raises:
            MissingStatsError: the run normalises and the ``-i`` model has no statistics.
        """
        if self.continue_training and self.trained_stats is None and self.normalize:
            # the zoo would start from fresh statistics: every input the model knew would be
            # rescaled (the v1 ppo-noise run started that way, J 1.0 -> 1.7)
            ta = Path(self.trained_agent)
            where = expected_vecnormalize(ta, str(self.env_name))
            if checkpoint_steps(ta) is not None:
                where += ("; a checkpoint continues with its own statistics only: the run's "
                          "others are of another step")
            raise MissingStatsError(
                f"argument -i/--trained-agent: no VecNormalize statistics found for {ta} "
                f"(expected {where}); put the statistics it was trained with there, or pass "
                "-params normalize:False if it was trained without normalisation")
        env = super().create_envs(n_envs, eval_env, no_log)
        if self.trained_stats is None:
            return env
        from stable_baselines3.common.vec_env import VecNormalize

        # the zoo wrapped the env in fresh (or its <dir>/<env>/) statistics, which change no
        # state of the env; the agent's own replace them
        base = env.venv if isinstance(env, VecNormalize) else env
        print(f"Loading the trained agent's VecNormalize stats {self.trained_stats}")
        env = VecNormalize.load(str(self.trained_stats), base)
        if eval_env:
            env.training, env.norm_reward = False, False
        return env

    def create_callbacks(self) -> None:
        """The zoo's callbacks; the run callback of the yml
        (:class:`~eye_gym.agents.rl.callbacks.BioEyeRunCallback`) is told the run folder, so
        that ``metadata.json`` is written whatever the VecEnv (a SubprocVecEnv's Monitor files,
        where the callback otherwise finds it, are out of its reach)."""
        super().create_callbacks()
        from eye_gym.agents.rl.callbacks import BioEyeRunCallback

        for cb in self.callbacks:
            if isinstance(cb, BioEyeRunCallback):
                cb.run_dir = Path(self.save_path)

    def setup_experiment(self):
        """The zoo's set-up; a model continued from a checkpoint gets that checkpoint's own
        replay buffer (the zoo loads only ``replay_buffer.pkl`` beside the model)."""
        result = super().setup_experiment()
        if result is not None and self.continue_training:
            model = result[0]
            own = replay_buffer_for(self.trained_agent)
            if own is not None and hasattr(model, "load_replay_buffer"):
                print(f"Loading the checkpoint's replay buffer {own}")
                model.load_replay_buffer(str(own))
        return result


class ZooRun:
    """One run of the zoo's ``train()`` steps with :class:`BioEyeExperimentManager`.

    Args:
        args: the namespace of the zoo's train flags (``rl_zoo3/train.py``'s names), already
            checked; ``env_kwargs`` / ``eval_env_kwargs`` / ``hyperparams`` as dicts.

    Attributes:
        manager: the manager once built (None before, and for a run that failed earlier).
    """

    def __init__(self, args: argparse.Namespace,
                 manager_class: type[BioEyeExperimentManager] = BioEyeExperimentManager) -> None:
        self.args = args
        self.manager_class = manager_class
        self.manager: BioEyeExperimentManager | None = None

    @property
    def run_dir(self) -> Path | None:
        """The run folder (None before the manager exists and for ``-optimize``)."""
        em = self.manager
        return None if em is None or em.optimize_hyperparameters else Path(em.save_path)

    def run(self) -> Path | None:
        """Train (or optimise) as ``python -m rl_zoo3.train`` does; returns the run folder
        (None for ``-optimize``). A run that fails leaves no stub folder behind (one with no
        model saved is removed)."""
        try:
            self._train()
        except BaseException:
            d = self.run_dir
            if d is not None and d.is_dir() and not any(d.glob("*.zip")):
                shutil.rmtree(d, ignore_errors=True)  # no model saved: a stub
            raise
        return self.run_dir

    def _train(self) -> None:
        import gymnasium as gym
        import numpy as np
        import torch as th
        from stable_baselines3.common.utils import set_random_seed

        a = self.args
        for module in a.gym_packages:
            importlib.import_module(module)
        gym.spec(a.env)  # registered (checked by the command line already)
        uuid_str = f"_{uuid.uuid4()}" if a.uuid else ""
        if a.seed < 0:  # a random seed, drawn as the zoo draws it
            a.seed = np.random.randint(2**32 - 1, dtype="int64").item()
        set_random_seed(a.seed)
        if a.num_threads > 0:
            th.set_num_threads(a.num_threads)
        print("=" * 10, a.env, "=" * 10)
        print(f"Seed: {a.seed}")
        if a.track:
            self._start_wandb()
        em = self.manager = self.manager_class(
            a, a.algo, a.env, a.log_folder, a.tensorboard_log, a.n_timesteps, a.eval_freq,
            a.eval_episodes, a.save_freq, a.hyperparams, a.env_kwargs, a.eval_env_kwargs,
            a.trained_agent, a.optimize_hyperparameters, a.storage, a.study_name, a.n_trials,
            a.max_total_trials, a.n_jobs, a.sampler, a.pruner, a.optimization_log_path,
            n_startup_trials=a.n_startup_trials, n_evaluations=a.n_evaluations,
            truncate_last_trajectory=a.truncate_last_trajectory, uuid_str=uuid_str,
            seed=a.seed, log_interval=a.log_interval, save_replay_buffer=a.save_replay_buffer,
            verbose=a.verbose, vec_env_type=a.vec_env, n_eval_envs=a.n_eval_envs,
            no_optim_plots=a.no_optim_plots, device=a.device, config=a.conf_file,
            show_progress=a.progress, trial_id=a.trial_id)
        results = em.setup_experiment()
        if results is None:
            em.hyperparameters_optimization()
            return
        model, saved_hyperparams = results
        if a.track:
            a.saved_hyperparams = saved_hyperparams
            self._wandb_run.config.setdefaults(vars(a))
        if model is not None:
            em.learn(model)
            em.save_trained_model(model)

    def _start_wandb(self) -> None:
        """``--track``: a Weights & Biases run syncing the tensorboard logs, as the zoo's."""
        import stable_baselines3 as sb3

        try:
            import wandb
        except ImportError as e:
            raise ImportError("--track needs Weights & Biases: pip install wandb") from e
        a = self.args
        a.command = " ".join(sys.orig_argv)
        name = f"{a.env}__{a.algo}__{a.seed}__{int(time.time())}"
        self._wandb_run = wandb.init(
            name=name, project=a.wandb_project_name, entity=a.wandb_entity,
            group=a.wandb_group, tags=[*a.wandb_tags, f"v{sb3.__version__}"],
            config=vars(a), sync_tensorboard=True, monitor_gym=True, save_code=True)
        a.tensorboard_log = f"runs/{name}"


def zoo_model(algo: str, config: str | Path, env_id: str, log_folder: str | Path,
              hyperparams: dict[str, Any] | None = None, seed: int = 0):
    """The model (with its VecEnv) that the zoo builds from the hyperparameter file ``config``
    with ``hyperparams`` overrides, through the manager's public ``setup_experiment``, with no
    evaluation and no checkpoints; its run folder goes into ``log_folder`` (used by the
    benchmarks, which time ``model.learn``)."""
    em = BioEyeExperimentManager(
        argparse.Namespace(), algo, env_id, str(log_folder), hyperparams=hyperparams,
        config=str(config), eval_freq=-1, seed=seed, verbose=0, device="cpu")
    model, _ = em.setup_experiment()
    return model
