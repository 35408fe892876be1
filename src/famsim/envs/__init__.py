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

Many seeds at once: :func:`make_vector` (Gymnasium's synchronous vector environment, one
famsim stand per seed). The physics, sensors and sampling are famsim's own: no new model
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
    gymnasium.register(id=SLIDER_ID, entry_point="famsim.envs.slider:SliderEnv")
if JOINT_ID not in gymnasium.registry:
    gymnasium.register(id=JOINT_ID, entry_point="famsim.envs.joint:JointEnv")


def make_vector(env_id: str, seeds, **kwargs):  # noqa: ANN001, ANN201 - gymnasium.vector.VectorEnv
    """A synchronous vector of ``len(seeds)`` environments ``env_id`` made with ``kwargs``,
    reset with one seed each: ``(vector_env, observations, infos)``."""
    seeds = [int(seed) for seed in seeds]
    if not seeds:
        raise ValueError("give at least one seed")
    vector = gymnasium.make_vec(env_id, num_envs=len(seeds), vectorization_mode="sync", **kwargs)
    observations, infos = vector.reset(seed=seeds)
    return vector, observations, infos


__all__ = ["JOINT_ID", "SLIDER_ID", "make_vector"]
