"""The registered laws as decentralised baseline policies: "RL vs Eq. 3" is one loop.

:func:`law_policy` wraps a registered law (``coupled``, ``passivity``, ``saturated`` or any law
registered later) as a policy over the environments' observations. Each robot's action is
computed from its own observation row only — its measured errors and the messages in its
neighbour slots — by the law's own compiled function with the scenario's packed gains, so a
rollout through an environment reproduces :func:`formationlab.simulate` to the bit.

Examples
--------
>>> from formationlab import simulate
>>> from formationlab.envs import parallel_env
>>> env = parallel_env("latency-oscillation", integration__duration=0.5)
>>> policy = law_policy("coupled", env)
>>> obs, infos = env.reset()                 # unseeded: the scenario's own seed
>>> while env.agents:
...     obs, rewards, terminations, truncations, infos = env.step(policy(obs))
>>> run = simulate("latency-oscillation", integration__duration=0.5)
>>> bool(np.array_equal(env.unwrapped.batch.body[0], run.log[-1, :, :5]))
True
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from formationlab.envs._kernel import N_OWN, N_SLOT
from formationlab.errors import ConfigError

__all__ = ["LawPolicy", "law_policy"]


class LawPolicy:
    """A registered law as a policy: observation rows → ν rows, one robot at a time.

    Build it with :func:`law_policy`. Call it with the observations of a
    :func:`~formationlab.envs.parallel_env` (a dict agent → row; returns a dict agent → ν) or
    with an array ``(..., D)`` of rows (a team ``(N, D)`` or a batch ``(B, N, D)``; returns
    ``(..., 2)``). A law with a state (the passivity filter x̂) keeps one per robot, started
    from the robot's first observation after construction or :meth:`reset` (as the engine
    starts it, ``x̂(0) = −A⁻¹ h̃(0)``).

    Parameters
    ----------
    law : Law
        The registered law.
    params : ndarray
        Its packed gains for the control period (``law.pack(gains, T)``).
    gains : mapping
        The validated gains (for the initial state of a law with one).

    Examples
    --------
    >>> policy = law_policy("saturated")
    >>> row = np.zeros(14); row[0] = 10.0; row[4] = row[9] = 1.0   # 10 m off, two neighbours
    >>> policy(row[None])[0, 0].round(3)                           # −kg·tanh(10) − 2·kf·tanh(10)
    np.float64(-2.0)
    """

    def __init__(self, law: Any, params: np.ndarray, gains: Mapping[str, Any]) -> None:
        self.law = law
        self.params = np.ascontiguousarray(params, dtype=np.float64)
        self.gains = dict(gains)
        self.state_size = max(int(law.state_size), 1)
        self._state: np.ndarray | None = None  # array calls: (..., S)
        self._fresh: np.ndarray | None = None  # rows to start at the next call
        self._agent_state: dict[Any, np.ndarray] = {}
        self._edge_cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def name(self) -> str:
        return self.law.name

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start the law's state again at the next call: every robot's, or only those where
        ``mask`` is true (a mask over teams ``(B,)`` or over robots ``(B, N)``)."""
        if mask is None or self._state is None:
            self._state = None
            self._fresh = None
            self._agent_state = {}
            return
        mask = np.asarray(mask, dtype=bool)
        lead = self._state.shape[:-1]
        mask = mask.reshape(mask.shape + (1,) * (len(lead) - mask.ndim))
        self._fresh = np.broadcast_to(mask, lead) | (False if self._fresh is None else self._fresh)

    def __call__(self, observations: Any) -> Any:
        if isinstance(observations, Mapping):
            return self._dict(observations)
        return self._array(observations)

    def _dict(self, observations: Mapping[Any, np.ndarray]) -> dict[Any, np.ndarray]:
        agents = list(observations)
        if not agents:
            return {}
        rows = np.stack([np.asarray(observations[a], dtype=np.float64) for a in agents])
        state = np.empty((len(agents), self.state_size))
        fresh = np.zeros(len(agents), dtype=bool)
        for k, agent in enumerate(agents):
            kept = self._agent_state.get(agent)
            if kept is None:
                fresh[k] = True
            else:
                state[k] = kept
        nu = self._rows(rows, state, fresh)
        for k, agent in enumerate(agents):
            self._agent_state[agent] = state[k].copy()
        return {agent: nu[k] for k, agent in enumerate(agents)}

    def _array(self, observations: Any) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim < 1 or (obs.shape[-1] - N_OWN) % N_SLOT or obs.shape[-1] < N_OWN:
            raise ConfigError(
                "observations", f"an array of shape {obs.shape}",
                f"rows of {N_OWN} + {N_SLOT}·k columns (formationlab.envs observations)",
            )  # fmt: skip
        lead = obs.shape[:-1]
        if self._state is None or self._state.shape[:-1] != lead:
            self._state = np.empty((*lead, self.state_size))
            self._fresh = None
        fresh = np.ones(lead, dtype=bool) if self._fresh is None else self._fresh
        state = self._state.reshape(-1, self.state_size)
        nu = self._rows(obs.reshape(-1, obs.shape[-1]), state, fresh.reshape(-1))
        self._fresh = np.zeros(lead, dtype=bool)
        return nu.reshape((*lead, 2))

    def _rows(self, rows: np.ndarray, state: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        """ν of independent robots ``rows (M, D)``; ``state (M, S)`` advanced in place, its
        ``fresh`` rows started from their observation first. One call of the law's kernel."""
        m = len(rows)
        eh = np.ascontiguousarray(rows[:, 0:2])
        ev = np.ascontiguousarray(rows[:, 2:4])
        slots = rows[:, N_OWN:].reshape(m, -1, N_SLOT)
        ptr, idx, nh, nv = _edges(slots, self._edge_cache)
        if fresh.any():
            if self.law.initial_state is not None:
                start = np.zeros((int(fresh.sum()), self.state_size))
                start[:, : self.law.state_size] = self.law.initial_state(self.gains, eh[fresh])
                state[fresh] = start
            else:
                state[fresh] = 0.0
        law_state = np.ascontiguousarray(state)
        nu = np.empty((m, 2))
        self.law.kernel(self.params, eh, ev, ptr, idx, nh, nv, law_state, nu, 0, m)
        state[:] = law_state
        return nu


def _edges(slots: np.ndarray, cache: dict) -> tuple[np.ndarray, ...]:
    """Each robot's messages as the law kernel's edges ``(ptr, idx, nh, nv)``: robot by robot,
    in slot order (the topology's), so that sums run in the engine's order. Who a message came
    from is not in the observation: a decentralised law reads the messages, not the sender
    (the registered laws never read ``idx``); each edge names its receiver, so that any lookup
    stays in bounds."""
    m, slot_count = slots.shape[:2]
    present = slots[:, :, 0] > 0.5
    if present.all():
        key = (m, slot_count)
        if key not in cache:
            cache.clear()
            ptr = np.arange(m + 1, dtype=np.int64) * slot_count
            cache[key] = (ptr, np.repeat(np.arange(m, dtype=np.int64), slot_count))
        ptr, idx = cache[key]
        nh = np.ascontiguousarray(slots[:, :, 1:3]).reshape(-1, 2)
        nv = np.ascontiguousarray(slots[:, :, 3:5]).reshape(-1, 2)
        return ptr, idx, nh, nv
    ptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(present.sum(axis=1), out=ptr[1:])
    sent = slots[present]
    idx = np.repeat(np.arange(m, dtype=np.int64), np.diff(ptr))
    return ptr, idx, np.ascontiguousarray(sent[:, 1:3]), np.ascontiguousarray(sent[:, 3:5])


def law_policy(name: str, scenario: Any = None, **gains: Any) -> LawPolicy:
    """A registered law as a decentralised policy over the environments' observations.

    Parameters
    ----------
    name : str
        A registered law (``coupled``, ``passivity``, ``saturated``, …).
    scenario : environment, Scenario, dict, path or name, optional
        Where the gains and the control period come from: an environment of
        :mod:`formationlab.envs` (its scenario) or anything :func:`formationlab.simulate`
        takes. The scenario's gains are used when its law is ``name``; otherwise, and without
        a scenario, the law's defaults (control period 0.01 s).
    **gains
        Gains that replace those (validated as in a scenario's ``law`` section).

    Returns
    -------
    LawPolicy

    Examples
    --------
    >>> policy = law_policy("coupled", kg=2.0)
    >>> row = np.zeros(14); row[0] = 1.0; row[4] = row[9] = 1.0   # 1 m off, neighbours on slot
    >>> policy(row[None]).tolist()                                 # −kg·1 − kf·(2·1 − 0)
    [[-3.0, -0.0]]
    """
    from formationlab.laws import get_law
    from formationlab.simulation import to_scenario

    law = get_law(name)
    period = 0.01
    given: dict[str, Any] = {}
    if scenario is not None:
        # an environment (or a Gymnasium wrapper of one: its unwrapped env) knows its scenario
        sc = getattr(getattr(scenario, "unwrapped", scenario), "scenario", None)
        sc = to_scenario(scenario) if sc is None else sc
        period = sc.integration.control_period
        if sc.law.name == name:
            given = dict(sc.law.model_extra or {})
    given.update(gains)
    parsed = law.parse_gains(given, prefix="law")
    return LawPolicy(law, law.pack(parsed, period), parsed)
