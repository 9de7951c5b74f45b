"""RayVecEnv: stable-baselines3's ``VecEnv`` over environments in Ray actors, on any node of a cluster.

It is ``SubprocVecEnv`` with Ray actors for processes: each actor (one CPU)
builds its env from a picklable function, steps it, and resets it when an
episode ends (the final observation goes to ``info["terminal_observation"]``,
as sb3 expects); seeds and options follow ``VecEnv.seed`` / ``set_options``.
On one machine it gives ``SubprocVecEnv``'s results for the same seeds (test).
"""

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

from vt_drake.cluster import connect


class _EnvActor:
    def __init__(self, env_fn):
        self.env = env_fn()

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def reset(self, seed, options):
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info = {}
        if done:
            info["terminal_observation"] = observation
            observation, reset_info = self.env.reset()
        return observation, reward, done, info, reset_info

    def call(self, name, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def get_attr(self, name):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name):
        try:
            self.env.get_wrapper_attr(name)
            return True
        except AttributeError:
            return False

    def set_attr(self, name, value):
        setattr(self.env, name, value)

    def is_wrapped(self, wrapper_class):
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


class RayVecEnv(VecEnv):
    def __init__(self, env_fns, address: str | None = None):
        import ray

        connect(address)
        actor = ray.remote(num_cpus=1)(_EnvActor)
        self.actors = [actor.remote(fn) for fn in env_fns]
        observation_space, action_space = ray.get(self.actors[0].spaces.remote())
        self._pending, self.closed = None, False
        super().__init__(len(env_fns), observation_space, action_space)

    def _all(self, calls):
        import ray

        return ray.get(calls)

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [a.step.remote(action) for a, action in zip(self.actors, actions, strict=True)]

    def step_wait(self):
        results, self._pending = self._all(self._pending), None
        observations, rewards, dones, infos, self.reset_infos = zip(*results, strict=True)
        return _stack_obs(observations, self.observation_space), np.stack(rewards), np.stack(dones), infos

    def reset(self):
        calls = [a.reset.remote(self._seeds[i], self._options[i]) for i, a in enumerate(self.actors)]
        observations, self.reset_infos = zip(*self._all(calls), strict=True)
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(observations, self.observation_space)

    def close(self) -> None:
        import ray

        if self.closed:
            return
        if self._pending is not None:
            self._all(self._pending)
        self._all([a.close.remote() for a in self.actors])
        for actor in self.actors:
            ray.kill(actor)
        self.closed = True

    def get_images(self):
        return self._all([a.render.remote() for a in self.actors])

    def _targets(self, indices):
        return [self.actors[i] for i in self._get_indices(indices)]

    def has_attr(self, attr_name: str) -> bool:
        return all(self._all([a.has_attr.remote(attr_name) for a in self.actors]))

    def get_attr(self, attr_name, indices=None):
        return self._all([a.get_attr.remote(attr_name) for a in self._targets(indices)])

    def set_attr(self, attr_name, value, indices=None) -> None:
        self._all([a.set_attr.remote(attr_name, value) for a in self._targets(indices)])

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return self._all([a.call.remote(method_name, method_args, method_kwargs) for a in self._targets(indices)])

    def env_is_wrapped(self, wrapper_class, indices=None):
        return self._all([a.is_wrapped.remote(wrapper_class) for a in self._targets(indices)])
