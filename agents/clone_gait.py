"""Start a PPO policy as a hand-designed closed-loop gait: behaviour cloning, then the critic.

    python -m agents.clone_gait configs/ppo_straight_demo.yaml --seed S --out runs/straight_demo_bc/sS
    python -m agents.train configs/ppo_straight_demo.yaml --seed S --out runs/straight_demo/sS
    python -m agents.clone_gait configs/ppo_straight_table_demo.yaml --seed S --out runs/straight_table_bc/sS \
        --gait agents/data/optimized_gaits/straight_table.json

The demonstrator is the stroke-complete rule,
:class:`earthworm_gym.policies.StrokeCompleteController`: every actuator reverses together
once every one has completed its stroke. It reads only the observation (actuator lengths and
rates), so a memoryless policy can represent it, and on flat ground it plays the 0.8 s square
wave, the best gait of the grid search and of CMA-ES (145.6 mm/s).

With ``--gait PATH`` (a committed optimisation result, such as
``agents/data/optimized_gaits/straight_table.json``, the table that times a segment's two
actuators apart, 149.9 mm/s) the demonstrator is that periodic gait made a rule of the
observation, :class:`NearestPhaseRule`: it plays the gait's row for the phase whose
limit-cycle observation is nearest.

The policy of the config's ``ppo`` section (its network, ``log_std_init``) is fitted to the
rule by DAgger (Ross et al. 2011): round 0 rolls out the rule with Gaussian noise of the
policy's initial standard deviation added to its actions, each later round the policy being
fitted, sampled with its exploration noise, so that the data cover the states the policy
visits; every visited state is labelled with the rule's action and the policy's mean is
fitted to all labels so far (mean squared error). The observation statistics
(``VecNormalize``) are those of the states visited. Then the critic is fitted with the
policy and those statistics frozen (PPO updates of the value network only,
``--critic-steps``, rounded up to whole rollouts, at the ``ppo`` section's initial learning
rate held constant), so that the
fine-tuning run's first advantages are not a random critic's. The result, ``model.zip`` and
``vecnormalize.pkl`` in ``--out`` with the ``config.yaml`` it was fitted in, is what a
config's ``train.init_from`` starts from; ``clone.json`` there records the cloning's
settings (the demonstrator's gait file among them) and its numbers.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from earthworm_gym.gaits import Gait, gait_from_dict
from earthworm_gym.policies import GaitPolicy, StrokeCompleteController, actuator_columns

from .config import TrainConfig
from .train import (
    _new_normalization,
    build_ppo,
    evaluation_seed,
    load_config,
    make_eval_env,
    make_vec_env,
    observation_names,
    run_episodes,
    set_threads,
    task_metric,
    write_config,
)


def _policy_mean(model, obs_norm):  # noqa: ANN001, ANN202  (torch tensors)
    """The policy's action mean on normalised observations (a torch tensor)."""
    policy = model.policy
    latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs_norm))
    return policy.action_net(latent)


def fit_policy(model, obs_norm: np.ndarray, actions: np.ndarray, epochs: int,  # noqa: ANN001
               batch_size: int, learning_rate: float, generator: np.random.Generator) -> float:
    """Fit ``model``'s action mean to ``actions`` on ``obs_norm`` (Adam, mean squared
    error, minibatches in an order drawn from ``generator``); returns the final loss on all
    the data."""
    import torch

    params = [*model.policy.mlp_extractor.policy_net.parameters(),
              *model.policy.action_net.parameters()]
    optimizer = torch.optim.Adam(params, lr=learning_rate)
    x = torch.as_tensor(obs_norm, dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    for _ in range(epochs):
        order = generator.permutation(len(x))
        for start in range(0, len(x), batch_size):
            idx = torch.as_tensor(order[start:start + batch_size])
            loss = torch.mean((_policy_mean(model, x[idx]) - y[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        return float(torch.mean((_policy_mean(model, x) - y) ** 2))


def _set_actor_trainable(model, trainable: bool) -> None:  # noqa: ANN001
    for p in [*model.policy.mlp_extractor.policy_net.parameters(),
              *model.policy.action_net.parameters(), model.policy.log_std]:
        p.requires_grad_(trainable)


class NearestPhaseRule:
    """A periodic gait as a memoryless rule of the observation (actions (N, 2n) for raw
    observations (N, D)): the gait is played open loop in ``config``'s environment (robot 0,
    reset seed 0) for ``cycles`` periods, the last period's actuator lengths and rates
    (the newest frame's ``length_*`` and ``rate_*`` columns) are recorded phase by phase,
    and a state gets the gait's action of the phase whose record is nearest, each column
    scaled by its standard deviation over the recorded period (at least
    :data:`MIN_SCALE`, so that a column that hardly moves does not outweigh the others). On
    the limit cycle it plays the gait itself; ``ValueError`` (naming ``gait``) for a gait of
    another number of segments, one whose period is not a whole number of control steps or
    whose actuators do not repeat from the last period but one to the last, and one with two
    phases of the same record, which a memoryless rule cannot tell apart.
    """

    #: The smallest column scale (the observation's lengths and rates lie in [-1, 1]).
    MIN_SCALE = 0.05

    def __init__(self, config: TrainConfig, gait: Gait, cycles: int = 10) -> None:
        params = config.robot.params()
        if gait.n_segments != params.n_segments:
            raise ValueError(f"gait: {gait.n_segments} segments, the config's robot has "
                             f"{params.n_segments}")
        env = config.env.make_vector_env(1, params).unwrapped
        try:
            self._columns = np.concatenate(actuator_columns(env.observation_names))
            policy = GaitPolicy(gait, env.params, env.dt)
            length = policy.period_steps
            if not policy.whole_period:
                raise ValueError(f"gait: its period {gait.period_for(params):g} s is not a "
                                 f"whole number of control steps (dt = {env.dt:g} s)")
            steps = max(2, cycles) * length
            if steps > env.max_episode_steps:
                raise ValueError(f"cycles = {cycles}: {steps} control steps pass the "
                                 f"episode's {env.max_episode_steps}")
            obs, _ = env.reset(seed=0)
            record = []
            for k in range(steps):
                record.append(obs[0, self._columns])
                obs, *_ = env.step(policy.actions_at(np.array([k])))
        finally:
            env.close()
        #: Phase k's actuator lengths and rates (L, 4n) and action (L, 2n).
        self.orbit = np.array(record[-length:])
        self.table = policy.actions_at(np.arange(steps - length, steps))
        self._scale = np.maximum(self.orbit.std(axis=0), self.MIN_SCALE)
        if np.max(np.abs(self.orbit - np.array(record[-2 * length:-length])) / self._scale) > 1e-6:
            raise ValueError(f"gait: its actuators do not repeat from period to period after "
                             f"{cycles} periods from rest")
        gaps = np.linalg.norm((self.orbit[:, None] - self.orbit[None]) / self._scale, axis=2)
        if np.any(gaps[~np.eye(len(gaps), dtype=bool)] < 1e-6):
            raise ValueError("gait: two phases of its cycle have the same actuator lengths "
                             "and rates; a memoryless rule cannot tell them apart")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = (obs[:, None, self._columns] - self.orbit[None]) / self._scale
        return self.table[np.argmin(np.einsum("npk,npk->np", x, x), axis=1)]


@dataclasses.dataclass(frozen=True)
class CloneArgs:
    """How the gait is cloned (the command line's options)."""

    rounds: int = 4              # DAgger rounds (round 0: the rule's own states)
    steps_per_round: int = 400   # control steps per round, on every robot of the config
    epochs: int = 30             # passes over the data per fit
    batch_size: int = 1024
    learning_rate: float = 1e-3  # of the fit (Adam)
    critic_steps: int = 200_000  # PPO steps with the policy frozen
    lo: float = 0.25             # the stroke-complete rule's thresholds
    hi: float = 0.25
    gait: Path | None = None     # a gait optimisation's JSON: NearestPhaseRule of its best

    def __post_init__(self) -> None:
        for name in ("rounds", "steps_per_round", "epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be >= 1")
        if self.critic_steps < 0:
            raise ValueError(f"critic_steps = {self.critic_steps!r}: must be >= 0")
        if not self.learning_rate > 0.0:
            raise ValueError(f"learning_rate = {self.learning_rate!r}: must be > 0")
        StrokeCompleteController.check_thresholds(self.lo, self.hi)
        if self.gait is not None:
            if (self.lo, self.hi) != (CloneArgs.lo, CloneArgs.hi):
                raise ValueError(f"lo = {self.lo!r}, hi = {self.hi!r}: the stroke-complete "
                                 "rule's thresholds, which a gait's rule (gait) does not use")
            self.load_gait()

    def load_gait(self) -> Gait:
        """``gait``'s best gait (``ValueError`` naming ``gait`` for a missing or bad file)."""
        path = Path(self.gait)
        if not path.is_file():
            raise ValueError(f"gait = {str(self.gait)!r}: no such file (a gait optimisation's "
                             "JSON, e.g. agents/data/optimized_gaits/straight_table.json)")
        try:
            return gait_from_dict(json.loads(path.read_text())["best"]["gait"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"gait = {str(self.gait)!r}: not a gait optimisation's result "
                             f"(a JSON whose best.gait is a serialised gait): {exc!r}") from None

    def demonstrator(self, config: TrainConfig):  # noqa: ANN201  (obs (N, D) -> actions)
        """The rule cloned: :class:`NearestPhaseRule` of ``gait``'s best, or the
        stroke-complete rule."""
        if self.gait is None:
            return StrokeCompleteController(observation_names(config), self.lo, self.hi).actions
        return NearestPhaseRule(config, self.load_gait())


def clone(config: TrainConfig, out: Path, args: CloneArgs = CloneArgs()) -> dict[str, float]:
    """Fit a new PPO of ``config`` to the demonstrator (module docstring) and save
    it as ``out/model.zip`` and ``out/vecnormalize.pkl``; returns the fit's numbers (the
    last round's loss, the share of the rule's actions whose sign the deterministic policy
    matches on the last round's states, the training metric of the rule and of the cloned
    policy on the config's training evaluation episodes)."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor

    t = config.train
    if config.env.residual is not None:
        raise ValueError("env.residual: a residual policy corrects a controller's actions; "
                         "cloning a gait needs the environment's own actions (null)")
    rule = args.demonstrator(config)  # its errors before anything is written
    torch.manual_seed(t.seed)
    set_threads(t)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = _new_normalization(config, VecMonitor(make_vec_env(config, config.env.num_envs, t.seed)))
    model = build_ppo(config, env, t.seed, out)
    generator = np.random.default_rng(t.seed)
    raw_all: list[np.ndarray] = []
    label_all: list[np.ndarray] = []
    report: dict[str, float] = {}
    env.reset()
    for r in range(args.rounds):
        raw_round = []
        for _ in range(args.steps_per_round):
            raw = env.get_original_obs()
            label = rule(raw)
            raw_round.append(raw)
            if r == 0:  # the rule with the policy's exploration noise (its initial std)
                std = float(np.exp(config.ppo.log_std_init))
                act = np.clip(label + std * generator.standard_normal(label.shape), -1.0, 1.0)
            else:
                act, _ = model.predict(env.normalize_obs(raw), deterministic=False)
            env.step(act.astype(np.float32))
        raw_round_arr = np.concatenate(raw_round)
        raw_all.append(raw_round_arr)
        label_all.append(rule(raw_round_arr))
        raw_cat, label_cat = np.concatenate(raw_all), np.concatenate(label_all)
        loss = fit_policy(model, env.normalize_obs(raw_cat), label_cat, args.epochs,
                          args.batch_size, args.learning_rate, generator)
        with torch.no_grad():
            mean = _policy_mean(model, torch.as_tensor(env.normalize_obs(raw_round_arr),
                                                       dtype=torch.float32)).numpy()
        agree = float(np.mean(np.sign(mean) == np.sign(label_all[-1])))
        print(f"round {r}: {len(raw_cat)} states, loss {loss:.4f}, sign agreement on this "
              f"round's states {agree:.4f}", flush=True)
        report.update(loss=loss, sign_agreement=agree)
    name, metric = task_metric(config)
    eval_env = make_eval_env(config)
    try:
        eval_env.obs_rms = copy.deepcopy(env.obs_rms)
        report["cloned_" + name] = float(np.mean(run_episodes(
            model, eval_env, t.eval_episodes, metric, seed=evaluation_seed(config))[1]))
        report["rule_" + name] = float(np.mean(run_episodes(
            _RawObservationPolicy(rule, eval_env), eval_env, t.eval_episodes, metric,
            seed=evaluation_seed(config))[1]))
    finally:
        eval_env.close()
    print(f"on the training evaluation's episodes, {name}: the rule "
          f"{report['rule_' + name]:.2f}, the cloned policy {report['cloned_' + name]:.2f}",
          flush=True)
    if args.critic_steps > 0:  # at the ppo section's initial learning rate, held constant
        _set_actor_trainable(model, False)
        env.training = False  # the statistics stay those the policy was fitted with
        schedule = model.learning_rate
        model.learning_rate = config.ppo.learning_rate
        model._setup_lr_schedule()
        model.learn(total_timesteps=args.critic_steps, progress_bar=False)
        model.learning_rate = schedule  # what a loaded model rebuilds its schedule from
        model._setup_lr_schedule()
        env.training = True
        _set_actor_trainable(model, True)
        print(f"critic fitted over {model.num_timesteps} steps (whole rollouts) with the "
              "policy and the statistics frozen", flush=True)
    model.save(out / "model.zip")
    env.save(str(out / "vecnormalize.pkl"))
    write_config(config, out / "config.yaml")  # the environment the clone was fitted in
    settings = {f.name: (str(v) if isinstance(v := getattr(args, f.name), Path) else v)
                for f in dataclasses.fields(args)}
    (out / "clone.json").write_text(json.dumps({"args": settings, "report": report}, indent=1))
    env.close()
    return report


class _RawObservationPolicy:
    """``rule`` (of raw observations) behind SB3's ``predict`` on ``venv``'s normalised ones."""

    def __init__(self, rule, venv) -> None:  # noqa: ANN001
        self.rule, self.venv = rule, venv

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.rule(self.venv.get_original_obs()), None


def main(argv: list[str] | None = None) -> None:
    """The command line (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path, help="the YAML config whose network is cloned")
    ap.add_argument("--seed", type=int, help="train.seed (the network's and the data's)")
    ap.add_argument("--out", type=Path, required=True, help="the folder of model.zip")
    defaults = CloneArgs()
    for f in dataclasses.fields(CloneArgs):
        kind = Path if f.name == "gait" else type(getattr(defaults, f.name))
        ap.add_argument("--" + f.name.replace("_", "-"), type=kind, default=getattr(defaults, f.name))
    a = ap.parse_args(argv)
    overrides = {"train": {"seed": a.seed}} if a.seed is not None else {}
    try:
        config = load_config(a.config, overrides)
        args = CloneArgs(**{f.name: getattr(a, f.name) for f in dataclasses.fields(CloneArgs)})
        clone(config, a.out, args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
