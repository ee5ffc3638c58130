"""Bridges to the ecosystems a researcher uses beside mirl.

* :mod:`.rl`: stable-baselines3 baselines trained on L's Gymnasium env, their training
  directories, loading (nothing unpickled) and evaluation, and the ``rl`` method;
* :mod:`.export`: episode logs as the imitation library's trajectories (and the log reading
  the exporters share); :mod:`.minari_export`: Minari datasets of L's episodes;
* :mod:`.marl`: multi-agent training on the Patrol env (RLlib, or SuperSuit + SB3).
"""
