"""The typed configuration of a training run (:mod:`agents.train`): one dataclass per YAML section.

A config file (``configs/ppo_*.yaml``, the ``config.yaml`` a run writes) maps section names to
mappings of keys; :meth:`TrainConfig.from_yaml` reads one, fills the defaults and validates it
once, raising :class:`ConfigError` (a ``ValueError``) that names every unknown section or key,
every missing required key and every bad value with what is allowed, without building an
environment.
:meth:`TrainConfig.to_dict` gives the resolved config back as plain sections (what a run
saves as its ``config.yaml``, which reads back to an equal config).

Each section class checks its own fields on construction (types from its annotations, an
``int`` accepted for a ``float``, ranges from the field's ``check``), so a config built in
code is validated as one read from a file is.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar, TypeVar, Union

import gymnasium as gym

import earthworm_gym  # noqa: F401  (registers the environments)
from agents.run_folder import BEST_BY
from earthworm_gym import RobotParams, checks
from earthworm_gym.envs.registration import ENV_IDS
from earthworm_gym.yaml_files import load_yaml

__all__ = [
    "ConfigError",
    "EnvConfig",
    "FinetuneConfig",
    "NormalizeConfig",
    "PPOConfig",
    "RobotConfig",
    "TrainConfig",
    "TrainLoopConfig",
]

#: A field's value check: ``check(name, value)`` raises ``ValueError`` naming the field.
Check = Callable[[str, Any], object]


class ConfigError(ValueError):
    """Every problem found in a training config; ``errors`` holds one message per problem."""

    def __init__(self, errors: Sequence[str], source: str | None = None) -> None:
        self.errors = list(errors)
        self.source = source
        head = "invalid config" if source is None else f"invalid config {source!r}"
        super().__init__(head + ":\n  " + "\n  ".join(self.errors))


# ----------------------------------------------------------------------------- checks
def _rule(test: Callable[[Any], bool], allowed: str) -> Check:
    """A check raising ``"<name> = <value>: must be <allowed>"`` where ``test`` fails."""

    def check(name: str, value: Any) -> None:
        if not test(value):
            raise ValueError(f"{name} = {value!r}: must be {allowed}")

    return check


def _one_of(choices: Sequence[str]) -> Check:
    """A check raising ``"<name> = <value>: must be one of [...]"`` (checks.one_of)."""
    return lambda name, value: checks.one_of(name, value, choices)


def _layers(v: Any) -> bool:
    """A list of layer widths, each an int > 0 (``[]``: a linear map)."""
    return isinstance(v, list) and all(checks.is_integer(x) and x > 0 for x in v)


def _noise_beta(name: str, value: float) -> None:
    """The exponent of the noise's power spectral density ~ f^-beta, in the policy's range."""
    from earthworm_gym.integrations.colored_noise import BETA_RANGE

    lo, hi = BETA_RANGE
    if not lo <= value <= hi:
        raise ValueError(f"{name} = {value!r}: must be in [{lo:g}, {hi:g}]")


_UNIT = _rule(lambda v: 0 < v <= 1, "in (0, 1]")
_POSITIVE_OR_NULL = _rule(lambda v: v is None or v > 0, "> 0 or null")
_SCHEDULE = _one_of(("constant", "linear"))
_NET_ARCH = _rule(
    lambda v: (set(v) == {"pi", "vf"} and _layers(v["pi"]) and _layers(v["vf"]))
    if isinstance(v, dict) else _layers(v),
    "a list of ints > 0, or {pi: list, vf: list}",
)


def _field(default: Any = dataclasses.MISSING, check: Check | None = None) -> Any:
    """A config field: its default (none given: a required key) and its value check.

    A list or dict default is copied for each instance."""
    meta = {"check": check}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@functools.cache
def _field_types(cls: type) -> dict[str, tuple[type, ...]]:
    """Field name -> the classes its value may have, from the annotations of dataclass
    ``cls`` (``int | None`` -> (int, NoneType), ``dict[str, Any]`` -> (dict,))."""
    out = {}
    for name, hint in typing.get_type_hints(cls).items():
        union = typing.get_origin(hint) in (Union, types.UnionType)
        out[name] = tuple(typing.get_origin(a) or a for a in (typing.get_args(hint) if union else (hint,)))
    return out


#: Environment arguments a config sets elsewhere: ``env.kwargs`` may not hold them.
_SET_ELSEWHERE = {
    "params": "the robot is the robot section's (robot.config, robot.overrides)",
    "autoreset_mode": "training resets in the step that ends an episode (SAME_STEP, as SB3 "
                      "expects)",
}


def _env_kwargs(name: str, value: dict[str, Any]) -> None:
    for key, why in _SET_ELSEWHERE.items():
        if key in value:
            raise ValueError(f"{name}.{key}: not an environment argument here: {why}")


def _check_residual(name: str, value: Any) -> None:
    from agents.residual import check_residual

    check_residual(name, value)


# ----------------------------------------------------------------------------- sections
_S = TypeVar("_S", bound="_Section")


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Section:
    """Base of the section classes: field checks on construction, reading and writing.

    Sections are frozen; their list and dict values are the config's own copies, to be read,
    not changed (``dataclasses.replace`` makes a changed, re-validated copy)."""

    section: ClassVar[str]  # the section's name in the YAML file

    def __post_init__(self) -> None:
        errors = []
        for f in dataclasses.fields(self):
            try:
                object.__setattr__(self, f.name, self._checked(f, getattr(self, f.name)))
            except ValueError as exc:
                errors.append(str(exc))
        if errors:
            raise ConfigError(errors)

    @classmethod
    def _checked(cls, f: dataclasses.Field, value: Any) -> Any:
        """``value`` for field ``f``: an int made a float for a float field, a list or dict
        copied (the config does not share the caller's); raises ``ValueError`` naming
        ``<section>.<key>`` if it has the wrong type, is not finite or fails the field's check."""
        name = f"{cls.section}.{f.name}"
        allowed = _field_types(cls)[f.name]
        if allowed == (float,) and checks.is_integer(value):
            value = float(value)
        if (isinstance(value, bool) and bool not in allowed) or not isinstance(value, allowed):
            raise ValueError(f"{name} = {value!r}: must be of type "
                             f"{'/'.join(t.__name__ for t in allowed)}")
        if isinstance(value, float):
            checks.finite_real(name, value)
        if f.metadata["check"] is not None:
            f.metadata["check"](name, value)
        return copy.deepcopy(value) if isinstance(value, (list, dict)) else value

    @classmethod
    def from_dict(cls: type[_S], data: Mapping[str, Any]) -> _S:
        """The section of mapping ``data`` (absent keys take their defaults).

        Raises :class:`ConfigError` naming each unknown key, missing required key and bad
        value of the section (the values are checked once, by the construction)."""
        fields = dataclasses.fields(cls)
        names = [f.name for f in fields]
        errors = [f"unknown key {cls.section}.{key} (allowed: {sorted(names)})"
                  for key in data if key not in names]
        errors += [f"missing required key {cls.section}.{f.name}" for f in fields
                   if f.name not in data and f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING]
        values = {k: data[k] for k in names if k in data}
        if not errors:
            return cls(**values)  # the one check of the values (ConfigError naming each bad one)
        for f in fields:  # a key is wrong: name the bad values too
            if f.name in values:
                try:
                    cls._checked(f, values[f.name])
                except ValueError as exc:
                    errors.append(str(exc))
        raise ConfigError(errors)

    def to_dict(self) -> dict[str, Any]:
        """The section as a plain mapping, keys in declaration order (deep copies)."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class EnvConfig(_Section):
    """The environment: a registered id, the number of robots and the environment's arguments.

    ``kwargs`` go to the environment, which validates them (``params`` and
    ``autoreset_mode`` are refused: the config sets them elsewhere; ``dt``,
    the control period in s, defaults to 0.1). ``max_episode_steps`` None: the registered limit.
    ``residual`` None, or ``{controller, scale}``: the policy learns a correction of at most
    ``scale`` on a hand-designed controller's actions (:mod:`agents.residual`).
    """

    section: ClassVar[str] = "env"
    id: str = _field(check=_one_of(ENV_IDS))
    num_envs: int = _field(16, checks.positive)
    max_episode_steps: int | None = _field(None, _POSITIVE_OR_NULL)
    kwargs: dict[str, Any] = _field({}, _env_kwargs)
    residual: dict[str, Any] | None = _field(None, _check_residual)

    @property
    def control_dt(self) -> float:
        """The control period (s): ``kwargs["dt"]``, else the environments' default 0.1 s."""
        return float(self.kwargs.get("dt", 0.1))

    def check_arguments(self, params: RobotParams) -> None:
        """Check ``kwargs`` with ``params`` as the environment would, without building it:
        the common options (:class:`earthworm_gym.envs.options.EnvOptions`) and the task's
        own arguments (its task class, for one robot; no physics, no compilation).
        Raises ``ValueError`` (a bad value) or ``TypeError`` (an unknown argument)."""
        from earthworm_gym.envs.options import EnvOptions

        spec = gym.spec(self.id)
        options, task_kwargs = EnvOptions.split({**spec.kwargs, **self.kwargs, "params": params})
        entry = spec.entry_point
        env_class = gym.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
        task_class = getattr(env_class, "task_class", None)
        if task_class is not None:
            task_class(1, options.params, options.dt, **task_kwargs)

    def make_vector_env(self, num_envs: int, params: RobotParams) -> gym.vector.VectorEnv:
        """The native vector environment of ``num_envs`` robots with ``params``, reset in the
        step that ends an episode (``AutoresetMode.SAME_STEP``, which SB3 expects)."""
        kwargs = dict(self.kwargs)
        kwargs["params"] = params
        if self.max_episode_steps is not None:
            kwargs["max_episode_steps"] = self.max_episode_steps
        env = gym.make_vec(self.id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **kwargs)
        if self.residual is None:
            return env
        from agents.residual import residual_controller
        from earthworm_gym.wrappers import ResidualVectorAction

        controller = residual_controller(self.residual, params, self.control_dt,
                                         env.unwrapped.observation_names)
        return ResidualVectorAction(env, controller, self.residual["scale"])


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobotConfig(_Section):
    """The robot: ``config`` None gives the package's default robot (``RobotParams.default()``),
    a path that YAML file (a relative path from the current directory); ``overrides`` replace
    single parameters (SI units, names of :class:`earthworm_gym.RobotParams`)."""

    section: ClassVar[str] = "robot"
    config: str | None = _field(None)
    overrides: dict[str, Any] = _field({})

    def params(self) -> RobotParams:
        """The validated robot parameters (``ValueError`` for a missing file or a bad value)."""
        if self.config is None:
            return RobotParams.default(**self.overrides)
        path = Path(self.config)
        if not path.is_file():
            raise ValueError(f"robot.config = {self.config!r}: no such file (a relative path is "
                             f"from the current directory, {str(Path.cwd())!r}; null: the "
                             "package's default robot)")
        return RobotParams.from_yaml(path, **self.overrides)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PPOConfig(_Section):
    """PPO's hyperparameters (stable-baselines3's names) and its policy's exploration noise.

    ``lr_schedule`` "linear": the rate decays to 0 over ``train.total_timesteps``.
    ``net_arch``: one list of layer widths for both networks, or ``{pi: [...], vf: [...]}``
    (``[]`` is a linear map). ``use_sde``: generalised state-dependent exploration (Raffin et
    al. 2022), noise that is a function of the state, resampled every ``sde_sample_freq``
    steps (-1: once per rollout). ``noise_beta``: exploration noise coloured in time, power
    spectral density ~ f^-noise_beta (0: SB3's white noise; 1: pink;
    :mod:`earthworm_gym.integrations.colored_noise`), in sequences of ``noise_steps`` steps.
    ``mirror_symmetric``: a policy equivariant and a value invariant under the left-right
    mirror by construction, on mirror-symmetric normalisation statistics
    (:mod:`earthworm_gym.integrations.mirror`; needs coloured noise and a task that
    declares its mirror).
    """

    section: ClassVar[str] = "ppo"
    learning_rate: float = _field(3e-4, checks.positive)
    lr_schedule: str = _field("constant", _SCHEDULE)
    n_steps: int = _field(128, checks.positive)  # steps per robot and rollout
    batch_size: int = _field(256, checks.positive)
    n_epochs: int = _field(10, checks.positive)
    gamma: float = _field(0.99, _UNIT)
    gae_lambda: float = _field(0.95, _UNIT)
    clip_range: float = _field(0.2, checks.positive)
    ent_coef: float = _field(0.0, checks.non_negative)
    vf_coef: float = _field(0.5, checks.positive)
    max_grad_norm: float = _field(0.5, checks.positive)
    target_kl: float | None = _field(None, _POSITIVE_OR_NULL)
    net_arch: list[int] | dict[str, list[int]] = _field([64, 64], _NET_ARCH)
    log_std_init: float = _field(0.0)
    use_sde: bool = _field(False)
    sde_sample_freq: int = _field(-1, _rule(lambda v: v == -1 or v > 0, "-1 or > 0"))
    activation: str = _field("tanh", _one_of(("tanh", "relu")))
    noise_beta: float = _field(0.0, _noise_beta)
    noise_steps: int = _field(1000, _rule(lambda v: v >= 4, ">= 4"))
    mirror_symmetric: bool = _field(False)


@dataclasses.dataclass(frozen=True, kw_only=True)
class NormalizeConfig(_Section):
    """``VecNormalize``'s settings (its gamma is PPO's)."""

    section: ClassVar[str] = "normalize"
    norm_obs: bool = _field(True)
    norm_reward: bool = _field(True)
    clip_obs: float = _field(10.0, checks.positive)


@dataclasses.dataclass(frozen=True, kw_only=True)
class FinetuneConfig(_Section):
    """An optional fine-tuning run after the first: initialised from the first run's best
    model and normalisation statistics, ``total_timesteps`` more steps (0: none) with its own
    learning rate (schedule over these steps) and exploration-noise colour
    (:func:`agents.train.stages`)."""

    section: ClassVar[str] = "finetune"
    total_timesteps: int = _field(0, checks.non_negative)
    learning_rate: float = _field(1e-4, checks.positive)
    lr_schedule: str = _field("constant", _SCHEDULE)
    noise_beta: float = _field(0.0, _noise_beta)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrainLoopConfig(_Section):
    """The run: its length and seed, evaluations, checkpoints and threads.

    ``best_by``: what "best" means for ``best_model.zip``: "reward", the evaluations' mean
    undiscounted return; "task", the task's training metric (``agents.tasks``: speed on
    Straight; on Turn and Waypoint the success rate, then the shorter mean episode).
    ``physics_threads`` None: Numba's default (all cores). ``init_from``: start the run
    from this saved model (a ``.zip``, with the normalisation statistics beside it as
    ``agents.evaluate`` pairs them; ``{seed}`` is replaced by ``seed``) instead of a new
    network: its weights, optimiser state, hyperparameters and statistics, with this
    config's learning rate and noise colour; the run counts its steps from 0. When this
    config's environment observes more columns than the saved model's (an option that adds
    sensors), the network is widened to them with zero weights, matched by column name
    (:mod:`agents.observation_transfer`): it starts as the saved policy, with a fresh
    optimiser and the new columns' statistics measured on its own steps.
    """

    section: ClassVar[str] = "train"
    total_timesteps: int = _field(check=checks.positive)  # of the first stage
    seed: int = _field(0, checks.non_negative)
    eval_every: int = _field(20_000, checks.positive)  # steps between evaluations
    eval_episodes: int = _field(8, checks.positive)
    best_by: str = _field("reward", _one_of(BEST_BY))
    checkpoint_every: int = _field(100_000, checks.positive)  # steps
    torch_threads: int = _field(1, checks.positive)
    physics_threads: int | None = _field(None, _rule(lambda v: v is None or v > 0,
                                                     "> 0 or null (all cores)"))
    progress_bar: bool = _field(True)
    init_from: str | None = _field(None, _rule(
        lambda v: v is None or (isinstance(v, str) and v.endswith(".zip")),
        "null or the path of a saved model (.zip)"))

    def init_model(self) -> Path | None:
        """``init_from`` with ``{seed}`` filled in (None: a new network); ``ValueError``
        naming the field if the file or its statistics are missing."""
        if self.init_from is None:
            return None
        path = Path(self.init_from.replace("{seed}", str(self.seed)))
        from .evaluate.learned import vecnormalize_path

        for need in (path, vecnormalize_path(path)):
            if not need.is_file():
                raise ValueError(f"train.init_from = {self.init_from!r}: {str(need)!r} does not "
                                 "exist")
        return path


# ----------------------------------------------------------------------------- the config
@dataclasses.dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """A whole training config, one attribute per YAML section (in the file's order).

    Construction checks the rules across sections (``ppo.batch_size <= n_steps * num_envs``;
    a coloured ``finetune.noise_beta`` needs a coloured first stage; coloured noise excludes
    gSDE); :meth:`from_dict` and :meth:`from_yaml` also check the robot and the
    environment's arguments (:meth:`EnvConfig.check_arguments`, nothing built).
    """

    env: EnvConfig
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    normalize: NormalizeConfig = dataclasses.field(default_factory=NormalizeConfig)
    finetune: FinetuneConfig = dataclasses.field(default_factory=FinetuneConfig)
    train: TrainLoopConfig

    def __post_init__(self) -> None:
        problem = self._cross_section_problem()
        if problem is not None:
            raise ConfigError([problem])

    def _cross_section_problem(self) -> str | None:
        """The first rule across sections that the config breaks, else None."""
        ppo, finetune = self.ppo, self.finetune
        rollout = ppo.n_steps * self.env.num_envs
        if ppo.batch_size > rollout:
            return f"ppo.batch_size = {ppo.batch_size}: must be <= n_steps * num_envs = {rollout}"
        if finetune.noise_beta > 0.0 and ppo.noise_beta == 0.0:
            return (f"finetune.noise_beta = {finetune.noise_beta!r}: needs coloured noise in the "
                    "first stage (ppo.noise_beta > 0)")
        if ppo.mirror_symmetric and ppo.noise_beta == 0.0:
            return ("ppo.mirror_symmetric = true: needs coloured noise (ppo.noise_beta > 0; "
                    "the symmetric policy extends the coloured-noise one)")
        if ppo.noise_beta > 0.0 and ppo.use_sde:
            return (f"ppo.noise_beta = {ppo.noise_beta!r} with ppo.use_sde = true: coloured noise "
                    "replaces the white noise, not gSDE's (set noise_beta 0)")
        return None

    @classmethod
    def sections(cls) -> dict[str, type[_Section]]:
        """Section name -> section class, in the file's order."""
        hints = typing.get_type_hints(cls)
        return {f.name: hints[f.name] for f in dataclasses.fields(cls)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> TrainConfig:
        """The validated config of ``data`` (section -> key -> value; an absent or null
        section takes its defaults).

        Raises :class:`ConfigError` (``source``, e.g. the file, in its message) naming every
        unknown section or key, missing required key and bad value (with what it allows);
        then, for a config whose keys are all valid, a robot or environment argument that
        the robot or the task refuses, or the first broken rule across sections.
        """
        sections = cls.sections()
        if not isinstance(data, Mapping):
            raise ConfigError([f"the config must be a mapping of sections {sorted(sections)}"],
                              source)
        errors = [f"unknown section {name!r} (allowed: {sorted(sections)})"
                  for name in data if name not in sections]
        built: dict[str, _Section] = {}
        for name, section_cls in sections.items():
            given = data.get(name) or {}
            if not isinstance(given, Mapping):
                errors.append(f"section {name!r} must be a mapping")
                continue
            try:
                built[name] = section_cls.from_dict(given)
            except ConfigError as exc:
                errors.extend(exc.errors)
        if errors:
            raise ConfigError(errors, source)
        env, robot = typing.cast(EnvConfig, built["env"]), typing.cast(RobotConfig, built["robot"])
        try:  # the robot and the environment's arguments, by their own checks
            env.check_arguments(robot.params())
        except (ValueError, TypeError) as exc:
            raise ConfigError([f"env/robot: {exc}"], source) from None
        try:
            return cls(**built)
        except ConfigError as exc:
            raise ConfigError(exc.errors, source) from None

    @classmethod
    def from_yaml(cls, path: str | Path,
                  overrides: Mapping[str, Mapping[str, Any]] | None = None) -> TrainConfig:
        """Read and validate the YAML config file ``path``; ``overrides`` (section -> key ->
        value) replace or add keys of the file first. Raises ``ValueError`` as
        :meth:`from_dict` does, or for a missing file or one that is not a mapping."""
        path = Path(path)
        raw = load_yaml("config file", path) or {}
        if not isinstance(raw, dict):
            raise ValueError(f"config {str(path)!r} must be a mapping of sections "
                             f"{sorted(cls.sections())}")
        for name, values in (overrides or {}).items():
            if raw.get(name) is None:
                raw[name] = dict(values)
            elif isinstance(raw[name], dict):
                raw[name].update(values)
        return cls.from_dict(raw, source=str(path))

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The resolved config as plain sections, every key given (a run's ``config.yaml``)."""
        return {f.name: getattr(self, f.name).to_dict() for f in dataclasses.fields(self)}
