"""famsim's rigs as Gymnasium environments (optional extra ``famsim[interop]``).

Importing this package registers

- ``famsim/Slider-v0`` (:class:`famsim.envs.slider.SliderEnv`): one muscle on the slider,
  any built-in preset or preset file, stepped by :class:`famsim.stand.SimulatedStand`;
- ``famsim/Joint-v0`` (:class:`famsim.envs.joint.JointEnv`): the antagonistic joint, any
  built-in rig or rig file, stepped by the rig's compiled ``advance``.

::

    import gymnasium
    import famsim.envs

    env = gymnasium.make("famsim/Slider-v0", preset="pam-23mm-full", trajectory=my_trajectory)
    observation, info = env.reset(seed=1)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

Many seeds at once: :func:`make_vector`, :mod:`famsim.envs.vector`'s compiled vectors
(all stands stepped in one compiled call; also ``gymnasium.make_vec(env_id, num_envs=N,
vectorization_mode="vector_entry_point")``), with the same numbers as Gymnasium's
synchronous vector of single environments. The physics, sensors and sampling are famsim's own: no new model
is written here.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # pragma: no cover - the message is the point
    raise ImportError(
        "famsim.envs needs Gymnasium: install famsim's interop extra "
        "(pip install 'famsim[interop]', which brings gymnasium 1.4.0 and python-control 0.10.2)"
    ) from None

SLIDER_ID = "famsim/Slider-v0"
JOINT_ID = "famsim/Joint-v0"

if SLIDER_ID not in gymnasium.registry:
    gymnasium.register(
        id=SLIDER_ID,
        entry_point="famsim.envs.slider:SliderEnv",
        vector_entry_point="famsim.envs.vector:SliderVectorEnv",
    )
if JOINT_ID not in gymnasium.registry:
    gymnasium.register(
        id=JOINT_ID,
        entry_point="famsim.envs.joint:JointEnv",
        vector_entry_point="famsim.envs.vector:JointVectorEnv",
    )


def make_vector(env_id: str, seeds, *, vectorization_mode: str | None = None, **kwargs):  # noqa: ANN001, ANN201
    """A vector of ``len(seeds)`` environments ``env_id`` made with ``kwargs``, reset with one
    seed each: ``(vector_env, observations, infos)``.

    ``vectorization_mode``: ``"vector_entry_point"`` (the default: :mod:`famsim.envs.vector`,
    every stand stepped in one compiled call, the same numbers as the synchronous vector),
    ``"sync"`` (Gymnasium's synchronous vector, one environment after the other) or
    ``"async"``."""
    seeds = [int(seed) for seed in seeds]
    if not seeds:
        raise ValueError("give at least one seed")
    if vectorization_mode is None:
        compiled = gymnasium.spec(env_id).vector_entry_point is not None
        vectorization_mode = "vector_entry_point" if compiled else "sync"
    vector = gymnasium.make_vec(env_id, num_envs=len(seeds), vectorization_mode=vectorization_mode, **kwargs)
    observations, infos = vector.reset(seed=seeds)
    return vector, observations, infos


__all__ = ["JOINT_ID", "SLIDER_ID", "make_vector"]
