"""The native vector env: N HSBrake envs whose simulations advance in one parallel numba call.

``gymnasium.make_vec("HSBrake-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (or any
registered HSBrake id) returns a :class:`HSBrakeVectorEnv`. Each of its N envs is an ordinary
:class:`~brake_env.env.HSBrakeEnv` (scenario draws, observation, reward, info: the single env's own
code, each env with its own ``np_random``); only the simulation is batched
(:class:`~brake_env.batch_simulator.BatchSimulator`): one call advances every running train over the cores.
Env i of ``reset(seed=s)`` therefore reproduces ``gymnasium.make(id)`` reset with seed ``s + i``
and given the same actions, bit for bit (tested over whole episodes and across autoresets).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import copy

from .batch_simulator import BatchSimulator
from .env import HSBrakeEnv, unbatch_infos
from .simulator import Simulator, has_run_in

__all__ = ["HSBrakeVectorEnv", "stack_infos", "with_masks", "scatter_infos", "batch_groups"]


def with_masks(infos: dict[str, Any], n: int) -> dict[str, Any]:
    """Batched infos in which every env has every key: add the all-True ``_key`` masks (recursively)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        out[key] = with_masks(value, n) if isinstance(value, dict) else value
        out[f"_{key}"] = np.ones(n, dtype=np.bool_)
    return out


def stack_infos(infos: Sequence[dict[str, Any] | None]) -> dict[str, Any]:
    """Per-env info dicts -> one dict of arrays with ``_key`` masks, as Gymnasium's
    ``VectorEnv._add_info`` builds it env by env (same keys, dtypes and masks; tested), in one pass
    per key. ``None`` stands for an env with no info this step. Nested dicts recurse;
    ``final_obs`` and values of other types are object arrays."""
    n = len(infos)
    keys: dict[str, None] = {}
    for d in infos:
        if d:
            keys.update(dict.fromkeys(d))
    out: dict[str, Any] = {}
    for key in keys:
        idx = [i for i, d in enumerate(infos) if d is not None and key in d]
        first = infos[idx[0]][key]
        if key == "final_obs":
            arr = np.full(n, None, dtype=object)
            for i in idx:
                arr[i] = infos[i][key]
        elif isinstance(first, dict):
            arr = stack_infos([d[key] if d is not None and key in d else None for d in infos])
        elif type(first) in (int, float, bool) or isinstance(first, np.number):
            arr = np.zeros(n, dtype=type(first))
            arr[idx] = [infos[i][key] for i in idx]
        elif isinstance(first, np.ndarray):
            arr = np.zeros((n, *first.shape), dtype=first.dtype)
            arr[idx] = [infos[i][key] for i in idx]
        else:
            arr = np.full(n, None, dtype=object)
            for i in idx:
                arr[i] = infos[i][key]
        mask = np.zeros(n, dtype=np.bool_)
        mask[idx] = True
        out[key] = arr
        out[f"_{key}"] = mask
    return out


def scatter_infos(infos: dict[str, Any], rows: np.ndarray, n: int) -> dict[str, Any]:
    """Batched infos of the envs ``rows`` (arrays with a leading axis of len(rows)) as infos of all ``n`` envs:
    zeros elsewhere, the ``_key`` masks True at ``rows`` (recursively)."""
    mask = np.zeros(n, dtype=np.bool_)
    mask[rows] = True
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if isinstance(value, dict):
            out[key] = scatter_infos(value, rows, n)
        else:
            arr = np.zeros((n, *np.shape(value)[1:]), dtype=np.asarray(value).dtype)
            arr[rows] = value
            out[key] = arr
        out[f"_{key}"] = mask.copy()
    return out


def _autoreset_mode(value: Any) -> AutoresetMode:
    """An AutoresetMode from itself, its value ("NextStep") or its snake-case name ("next_step"), else a ValueError."""
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str):
        for mode in AutoresetMode:
            if value in (mode.value, mode.name.lower(), mode.value.lower()):
                return mode
    raise ValueError(f"autoreset_mode = {value!r}: must be 'next_step', 'same_step' or 'disabled' (or an AutoresetMode)")


def _shared_part(config: Any) -> Any:
    """What the envs of one vector env must have in common: everything but the scenario group, whose track
    model stands in for it."""
    import dataclasses

    from .env_config import ScenarioConfig

    return dataclasses.replace(config, scenario=ScenarioConfig(track=config.scenario.track))


def batch_groups(configs: Sequence[Any]) -> list[list[int]]:
    """The indices of ``configs`` (EnvConfig) grouped into sets that one vector env can hold (``configs=``): equal
    but for their scenario group, and on one track model; groups in order of first appearance."""
    groups: list[tuple[Any, list[int]]] = []          # (shared part, indices): configs need not be hashable
    for i, config in enumerate(configs):
        part = _shared_part(config)
        for known, indices in groups:
            if known == part:
                indices.append(i)
                break
        else:
            groups.append((part, [i]))
    return [indices for _, indices in groups]


def _check_configs(configs: Sequence[Any], num_envs: Any, env_kwargs: dict[str, Any]) -> list[Any]:
    """``configs`` as a list of EnvConfig that differ from the first in their scenario group alone, or a ValueError."""
    import dataclasses

    from .env_config import EnvConfig

    configs = list(configs)
    if env_kwargs:
        raise ValueError(f"configs given with keywords {sorted(env_kwargs)}: give one or the other")
    if not configs:
        raise ValueError("configs is empty: give one EnvConfig per env")
    if num_envs not in (1, len(configs)):
        raise ValueError(f"num_envs = {num_envs!r} with {len(configs)} configs: leave num_envs out or make them agree")
    for i, config in enumerate(configs):
        if not isinstance(config, EnvConfig):
            raise ValueError(f"configs[{i}] is a {type(config).__name__}: must be an EnvConfig")
    first = configs[0]
    shared = _shared_part(first)
    for i, config in enumerate(configs):
        if _shared_part(config) == shared:
            continue
        groups = [f.name for f in dataclasses.fields(EnvConfig) if f.name != "scenario"
                  and getattr(config, f.name) != getattr(first, f.name)]
        if groups:
            raise ValueError(f"configs[{i}] differs from configs[0] in {groups}: the envs of one vector env share "
                             "everything but their scenario group")
        raise ValueError(f"configs[{i}] has track {config.scenario.track!r}, configs[0] {first.scenario.track!r}: "
                         "one track model per vector env")
    return configs


class HSBrakeVectorEnv(VectorEnv):
    """N HSBrake-v0 envs stepped together (see the module docstring).

    - ``num_envs``: N >= 1; ``max_episode_steps``: an extra time limit in steps (as ``TimeLimit``), None
      for none (each env truncates at its own ``max_episode_s`` anyway); ``num_threads``: threads of the parallel kernel
      (default: every core); ``autoreset_mode``: ``"next_step"`` (Gymnasium's default: the step after an
      episode ends resets that env and ignores its action, reward 0) or ``"same_step"`` (the env resets
      within the step that ended it; the last observation and info are in ``infos["final_obs"]`` and
      ``infos["final_info"]``) or ``"disabled"`` (an env whose episode ended is not stepped again until
      ``reset(options={"reset_mask": ...})`` resets it: its observation stays the last one, its reward is 0, its
      flags False and its infos masked out; :meth:`retire` ends episodes early the same way); every other keyword
      goes to each :class:`HSBrakeEnv` (as for ``gym.make``).
    - ``configs``: instead of keywords, one :class:`~brake_env.env_config.EnvConfig` per env, which may differ in
      their scenario group alone (speed, rail, irregularity, time limit; one track model for all): the envs of one
      evaluation, each on its own scenario, stepped in one batch. The observation, reward and actuator are the
      same for every env.
    - ``step``: actions ``(N, 4)``; returns observations ``(N, n_obs)``, rewards, terminations and
      truncations ``(N,)`` and infos as a dict of arrays with ``_key`` masks (Gymnasium's convention).
      A NaN or infinite action raises ``ValueError`` naming its env, before any env moves.
    - ``render()``: env 0's frame.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25, "autoreset_mode": AutoresetMode.NEXT_STEP}
    env_class: type = HSBrakeEnv          # the env each of the N is (a variant's vector env names its own)

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, num_threads: int | None = None,
                 prewarm: bool = True, render_mode: str | None = None, configs: Sequence[Any] | None = None,
                 **env_kwargs: Any) -> None:
        if configs is not None:
            configs = _check_configs(configs, num_envs, env_kwargs)
            num_envs = len(configs)
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs = {num_envs!r} is outside the allowed range [1, inf) (an integer)")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps = {max_episode_steps!r} is outside the allowed range [1, inf) or None")
        mode = _autoreset_mode(autoreset_mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.render_mode = render_mode
        if configs is None:
            self.envs = [self.env_class(render_mode=render_mode if i == 0 else None, **env_kwargs)
                         for i in range(self.num_envs)]
        else:
            self.envs = [self.env_class(config, render_mode=render_mode if i == 0 else None)
                         for i, config in enumerate(configs)]
        first = self.envs[0]
        if not isinstance(prewarm, (bool, np.bool_)):
            raise ValueError(f"prewarm = {prewarm!r}: must be True or False")
        # Pre-warming: the next episode of env i is predicted from a copy of its np_random (exact when
        # nothing else draws from it during the episode, i.e. without sensor noise) and its 1 s run-in
        # advances in a shadow train of the batch, in parallel with the running envs, so that the
        # reset finds it done. A wrong prediction is only a cache miss: the reset runs in as usual.
        self.prewarm = bool(prewarm) and not first.draws_during_episode and mode != AutoresetMode.DISABLED
        # the shadows also run the run-ins of an explicit reset() in parallel (exact with noise too)
        shadows = [Simulator(env.simulator.scenario) for env in self.envs]
        self.batch = BatchSimulator([env.simulator for env in self.envs] + shadows, num_threads=num_threads)
        self._shadows = self.batch.simulators[self.num_envs:]
        self._shadow_left = np.zeros(self.num_envs, dtype=np.int64)
        self._shadow_scenario: list[Any] = [None] * self.num_envs
        self.prewarm_hits = 0
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._steps_per_control = first._steps_per_control
        self._obs = np.zeros((self.num_envs, *self.single_observation_space.shape), dtype=np.float32)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._commands = np.zeros((self.batch.size, 4))
        self._running = np.zeros(self.batch.size, dtype=np.bool_)
        self._reset_once = False

    # ---------------------------------------------------------------- Gymnasium API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every env (or those of ``options["reset_mask"]``); env i gets seed ``seed + i``."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed has {len(seeds)} values: must be one integer or {self.num_envs} (one per env)")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] = {mask!r}: must be a bool array of shape ({self.num_envs},) "
                                 "with at least one True")
        per_env: list[dict[str, Any] | None] = [None] * self.num_envs
        self._run_in_ahead(np.flatnonzero(mask), seeds, options)
        for i in np.flatnonzero(mask):
            self._obs[i], per_env[i] = self._reset_env(i, seed=seeds[i], options=options or None)
            self._autoreset[i] = False
        self._reset_once = True
        return self._obs.copy(), stack_infos(per_env)

    def step(self, actions: Any):
        if self.autoreset_mode == AutoresetMode.DISABLED:
            return self._step_running(actions)
        n = self.num_envs
        resetting = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(n, np.bool_)
        run = np.flatnonzero(~resetting)
        obs_r, rew_r, term_r, trunc_r, infos_r, extras_r = self._advance(actions, run)
        obs = self._obs
        rewards = np.zeros(n)
        terminations = np.zeros(n, dtype=np.bool_)
        truncations = np.zeros(n, dtype=np.bool_)
        obs[run], rewards[run], terminations[run], truncations[run] = obs_r, rew_r, term_r, trunc_r
        ended = terminations | truncations
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        if len(run) == n and not (same_step and ended.any()):
            infos = with_masks(infos_r, n)            # the common case: every env stepped, none reset
            if any(e is not None for e in extras_r):
                infos.update(stack_infos(extras_r))
        else:
            per_env: list[dict[str, Any] | None] = [None] * n
            for i, info, extra in zip(run, unbatch_infos(infos_r, len(run)), extras_r):
                if extra:
                    info.update(extra)
                if same_step and ended[i]:
                    final_obs = obs[i].copy()
                    obs[i], reset_info = self._reset_env(i)
                    info = {"final_obs": final_obs, "final_info": info, **reset_info}
                per_env[i] = info
            for i in np.flatnonzero(resetting):
                obs[i], per_env[i] = self._reset_env(i)
            infos = stack_infos(per_env)
        self._autoreset = ended if not same_step else np.zeros(n, np.bool_)
        return obs.copy(), rewards, terminations, truncations, infos

    def _step_running(self, actions: Any):
        """``step`` without autoreset: the envs whose episodes have not ended advance, the others stay as they are
        (reward 0, flags False, infos masked out)."""
        n = self.num_envs
        if not self._reset_once:
            raise RuntimeError("step() called before reset(): call reset() first")
        running = np.array([not env._ended for env in self.envs])
        obs = self._obs
        rewards = np.zeros(n)
        terminations = np.zeros(n, dtype=np.bool_)
        truncations = np.zeros(n, dtype=np.bool_)
        if not running.any():
            return obs.copy(), rewards, terminations, truncations, {}
        run = np.flatnonzero(running)
        obs_r, rew_r, term_r, trunc_r, infos_r, extras_r = self._advance(actions, run)
        obs[run], rewards[run], terminations[run], truncations[run] = obs_r, rew_r, term_r, trunc_r
        infos = with_masks(infos_r, n) if len(run) == n else scatter_infos(infos_r, run, n)
        if any(e is not None for e in extras_r):
            full: list[dict[str, Any] | None] = [None] * n
            for i, extra in zip(run, extras_r):
                full[i] = extra
            infos.update(stack_infos(full))
        return obs.copy(), rewards, terminations, truncations, infos

    def retire(self, mask: Any) -> None:
        """End the episodes of the envs in ``mask`` (N booleans) now, as if they had terminated: with
        ``autoreset_mode="disabled"`` they are not stepped again until reset (an evaluation that knows an
        episode's outcome stops paying for its simulation)."""
        m = np.asarray(mask)
        if m.shape != (self.num_envs,) or m.dtype != np.bool_:
            raise ValueError(f"mask = {mask!r}: must be a bool array of shape ({self.num_envs},)")
        if self.autoreset_mode != AutoresetMode.DISABLED:
            raise ValueError("retire() needs autoreset_mode='disabled' (with autoreset, the next step would reset)")
        for i in np.flatnonzero(m):
            self.envs[i]._ended = True

    def _advance(self, actions: Any, run: np.ndarray):
        """Step the envs ``run`` (indices): validate their actions (a bad one raises ``ValueError``
        naming its env, before anything moves), advance their simulations in one batched call, then
        the envs' own reward, observation and info code over the batch. Returns, for those envs,
        observations, rewards, terminations, truncations (the time limit, as Gymnasium's
        ``TimeLimit``), infos as arrays, and the extra info of ended episodes."""
        if not self._reset_once:
            raise RuntimeError("step() called before reset(): call reset() first")
        n = self.num_envs
        acts = np.asarray(actions)
        if acts.shape != (n, 4):
            raise ValueError(f"actions have shape {acts.shape}: must be ({n}, 4), one row of 4 wheel actions per env")
        lead = self.envs[0]
        all_run = len(run) == n
        envs = self.envs if all_run else [self.envs[i] for i in run]
        commands_r = lead._batch_commands(envs, acts if all_run else acts[run], run)
        commands = self._commands
        commands[run] = commands_r
        state = self.batch.state
        wh, sc = state["wh"][:n], state["sc"][:n]
        before = lead._measure(wh, sc)
        running = self._running
        running[:] = False
        running[run] = True
        if self.prewarm:
            running[n:] = self._shadow_left >= self._steps_per_control
        self.batch.advance_steps(commands, self._steps_per_control, mask=running)
        if self.prewarm:
            self._shadow_left[running[n:]] -= self._steps_per_control
            for i in np.flatnonzero(running[n:] & (self._shadow_left < self._steps_per_control)):
                self._finish_shadow(i)
        if not all_run:
            wh, sc = wh[run], sc[run]
            before = tuple(b[run] for b in before)
        obs, rewards, terminations, truncations, infos, extras = lead._finish_steps(envs, wh, sc, commands_r, before)
        limit = self.max_episode_steps
        if limit is not None:                           # an extra limit, as gymnasium's TimeLimit adds
            truncations |= np.array([e._steps >= limit for e in envs], dtype=np.bool_)
        return obs, rewards, terminations, truncations, infos, extras

    # ---------------------------------------------------------------- resets and pre-warming
    def _reset_env(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset env i (taking its pre-warmed run-in if it is the scenario drawn), then pre-warm the next."""
        env = self.envs[i]
        if self.prewarm and self._shadow_scenario[i] is not None:
            self._finish_shadow(i)
        prepared = env.simulator._prepared
        out = env.reset(seed=seed, options=options)
        if prepared is not None and env.simulator.scenario == prepared[0]:
            self.prewarm_hits += 1
        if self.prewarm:
            self._predict(i)
        return out

    def _run_in_ahead(self, indices: Sequence[int], seeds: Sequence[int | None], options: dict[str, Any] | None) -> None:
        """Before resetting ``indices`` with these seeds and options: draw each env's scenario as its
        reset will (from a copy of the generator the seed gives), and run their run-ins in one
        parallel batch call, so that the resets find them done."""
        from gymnasium.utils import seeding

        scheduled: list[Any] = []
        mask = np.zeros(self.batch.size, dtype=np.bool_)
        for i in indices:
            env = self.envs[i]
            rng = seeding.np_random(seeds[i])[0] if seeds[i] is not None else copy.deepcopy(env.np_random)
            scenario = self._start_shadow(i, rng, dict(options or {}), scheduled)
            if scenario is not None:
                scheduled.append(scenario)
                mask[self.num_envs + i] = True
        if mask.any():
            steps = int(self._shadow_left[np.flatnonzero(mask[self.num_envs:])].min())
            self.batch.advance_steps(np.zeros((self.batch.size, 4)), steps, mask=mask)
            self._shadow_left[mask[self.num_envs:]] -= steps
            for i in np.flatnonzero(mask[self.num_envs:]):
                self._finish_shadow(i)

    def _predict(self, i: int) -> None:
        """Start the run-in of env i's next episode (autoreset: no seed, no options) in its shadow."""
        self._start_shadow(i, copy.deepcopy(self.envs[i].np_random), {})

    def _start_shadow(self, i: int, rng: Any, options: dict[str, Any], scheduled: Sequence[Any] = ()) -> Any:
        """Draw env i's next scenario from ``rng`` as its reset will, and start its run-in in shadow i;
        the scenario, or None when the reset will find its state anyway (the current scenario, a cached
        one, or one already ``scheduled``)."""
        env = self.envs[i]
        scenario, _ = env._draw_scenario(rng, options)
        if (scenario == env.simulator.scenario or has_run_in(scenario)
                or any(scenario == other for other in scheduled)):
            return None
        self._shadow_left[i] = self._shadows[i].begin_run_in(scenario)
        self._shadow_scenario[i] = scenario
        return scenario

    def _finish_shadow(self, i: int) -> None:
        """Complete shadow i's run-in (the few steps a control interval does not divide, or all of
        them if its env ends first) and hand the state to env i's simulator."""
        shadow = self._shadows[i]
        left = int(self._shadow_left[i])
        if left > 0:
            shadow._run_kernel(left)
        self.envs[i].simulator._prepared = (self._shadow_scenario[i], shadow.end_run_in())
        self._shadow_left[i] = 0
        self._shadow_scenario[i] = None

    def render(self):
        return self.envs[0].render()

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    # ---------------------------------------------------------------- per-env access (as SyncVectorEnv)
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call (or read) ``name`` on every env; a tuple of the results."""
        out = []
        for env in self.envs:
            attr = getattr(env, name)
            out.append(attr(*args, **kwargs) if callable(attr) else attr)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values: Any) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"values has {len(values)} entries: must be one or {self.num_envs}")
        for env, value in zip(self.envs, values):
            setattr(env, name, value)
