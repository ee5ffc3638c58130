# Env API misuse: each case is a clear error (or, for the legitimate neighbours, runs through)
# in the gym env (PenetrateEnv, raw and through gymnasium.make), the PettingZoo parallel and
# AEC envs and the native vector env. Valid start poses on the hallway map: (0, 7, 1), (0, 8, 1).

# --- PenetrateEnv (Gymnasium) ---------------------------------------------------------------

- id: gym-reset-options-list
  area: env
  note: PenetrateEnv.reset(options=[1, 2])
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options=[1, 2])
  expect: error
  raises: [TypeError]
  match: "options must be None or a dict"
  failed_at_base: true

- id: gym-reset-options-unknown-key
  area: env
  note: 'PenetrateEnv.reset(options={"patroler": ...}), a misspelt key, was ignored'
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patroler": [(0, 7, 1), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "unsupported reset options \\['patroler'\\]; the known ones are \\['patrollers'\\]"
  failed_at_base: true

- id: gym-reset-options-none
  area: env
  note: PenetrateEnv.reset(options=None) still resets
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    obs, info = env.reset(seed=0, options=None)
  expect: ok
  failed_at_base: false
  check: |
    assert obs.shape == (25,)
    assert info["t"] == 0

- id: gym-reset-options-empty
  area: env
  note: PenetrateEnv.reset(options={}) (what SB3, Minari and Gymnasium's wrappers pass) still resets
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    obs, info = env.reset(seed=0, options={})
    same, _ = env.reset(seed=0)
  expect: ok
  failed_at_base: false
  check: |
    assert (obs == same).all()
    assert info["t"] == 0

- id: gym-reset-patrollers-count
  area: env
  note: 'PenetrateEnv.reset(options={"patrollers": [one pose]}) for two patrollers'
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(0, 1, 0)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\] needs 2 \\(row, col, heading\\) poses"
  failed_at_base: false

- id: gym-reset-pose-wrong-length
  area: env
  note: PenetrateEnv.reset with a start pose of two numbers, (0, 7)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(0, 7), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[0\\] must be a \\(row, col, heading\\) triple of ints"
  failed_at_base: true

- id: gym-reset-pose-out-of-map
  area: env
  note: PenetrateEnv.reset with a start pose off the map, (0, 99, 1)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 1), (0, 99, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[1\\] = \\(0, 99, 1\\): \\(0, 99\\) is outside the map"
  failed_at_base: true

- id: gym-reset-pose-in-wall
  area: env
  note: PenetrateEnv.reset with a start pose inside a wall, (1, 2, 0)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(1, 2, 0), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[0\\] = \\(1, 2, 0\\): \\(1, 2\\) is '#', not a cell patrollers may stand on"
  failed_at_base: true

- id: gym-reset-pose-non-int
  area: env
  note: PenetrateEnv.reset with a float in a start pose, (0, 8.0, 1)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 1), (0, 8.0, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[1\\] must be a \\(row, col, heading\\) triple of ints"
  failed_at_base: true

- id: gym-reset-pose-bad-heading
  area: env
  note: PenetrateEnv.reset with heading 4 in a start pose
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 4), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[0\\] = \\(0, 7, 4\\): heading must be 0\\.\\.3"
  failed_at_base: true

- id: gym-reset-patrollers-valid
  area: env
  note: PenetrateEnv.reset with valid start poses (a numpy array too) places the patrollers
  python: |
    import numpy as np
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    _, info = env.reset(seed=0, options={"patrollers": [(0, 7, 1), (0, 8, 1)]})
    _, info_array = env.reset(seed=0, options={"patrollers": np.array([[0, 7, 1], [0, 8, 1]])})
  expect: ok
  failed_at_base: false
  check: |
    assert info["patroller_poses"] == ((0, 7, 1), (0, 8, 1))
    assert info_array["patroller_poses"] == ((0, 7, 1), (0, 8, 1))

- id: gym-step-before-reset
  area: env
  note: PenetrateEnv().step(1) before any reset stepped an un-reset world
  python: |
    from mirl_env import PenetrateEnv
    env = PenetrateEnv(map="hallway-v2")
    env.step(1)
  expect: error
  raises: [ResetNeeded]
  match: "step\\(\\) called before reset\\(\\); call reset\\(\\) first"
  failed_at_base: true

- id: gym-make-step-before-reset
  area: env
  note: gym.make(...).step(1) before reset (Gymnasium's order-enforcing wrapper refuses it)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.step(1)
  expect: error
  raises: [ResetNeeded]
  match: "reset"
  failed_at_base: false

- id: gym-step-after-end
  area: env
  note: PenetrateEnv.step after the episode was truncated
  python: |
    from mirl_env import PenetrateEnv
    env = PenetrateEnv(map="hallway-v2", max_steps=1)
    env.reset(seed=0, options={"patrollers": [(0, 7, 1), (0, 8, 1)]})
    env.step(1)
    env.step(1)
  expect: error
  raises: [RuntimeError]
  match: "after the episode terminated or was truncated; call reset\\(\\) first"
  failed_at_base: false

- id: gym-step-bool
  area: env
  note: PenetrateEnv.step(True) was taken as action 1
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    env.step(True)
  expect: error
  raises: [ValueError]
  match: "invalid action True for the subject: expected an int in 0\\.\\.4"
  failed_at_base: true

- id: gym-step-float
  area: env
  note: PenetrateEnv.step(1.5)
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    env.step(1.5)
  expect: error
  raises: [ValueError]
  match: "invalid action 1\\.5 for the subject"
  failed_at_base: false

- id: gym-step-0d-float-array
  area: env
  note: PenetrateEnv.step(np.array(1.5)) was taken as action 1
  python: |
    import numpy as np
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    env.step(np.array(1.5))
  expect: error
  raises: [ValueError]
  match: "invalid action array\\(1\\.5\\) for the subject"
  failed_at_base: true

- id: gym-step-array-of-shape-1
  area: env
  note: PenetrateEnv.step(np.array([3])), an array of shape (1,), is not an action
  python: |
    import numpy as np
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    env.step(np.array([3]))
  expect: error
  raises: [ValueError]
  match: "invalid action array\\(\\[3\\]\\) for the subject"
  failed_at_base: false

- id: gym-step-inf
  area: env
  note: PenetrateEnv.step(float("inf")) raised OverflowError from int()
  python: |
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    env.step(float("inf"))
  expect: error
  raises: [ValueError]
  match: "invalid action inf for the subject"
  failed_at_base: true

- id: gym-step-np-int64
  area: env
  note: PenetrateEnv.step(np.int64(1)) (what SB3 passes) still steps
  python: |
    import numpy as np
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    *_, info = env.step(np.int64(1))
  expect: ok
  failed_at_base: false
  check: |
    assert info["t"] == 1

- id: gym-step-0d-int-array
  area: env
  note: PenetrateEnv.step(np.array(3)), a 0-d integer array, still steps
  python: |
    import numpy as np
    import gymnasium as gym, mirl_env
    env = gym.make("mirl/Penetrate-Hallway-v2")
    env.reset(seed=0)
    *_, info = env.step(np.array(3))
  expect: ok
  failed_at_base: false
  check: |
    assert info["t"] == 1

- id: gym-make-unknown-kwarg
  area: env
  note: gym.make("mirl/Penetrate-Hallway-v2", frameskip=4) must be a TypeError (TorchRL retries on one)
  python: |
    import gymnasium as gym, mirl_env
    gym.make("mirl/Penetrate-Hallway-v2", frameskip=4)
  expect: error
  raises: [TypeError]
  match: "unknown override 'frameskip'"
  failed_at_base: true

- id: gym-unknown-kwarg-is-config-error-and-type-error
  area: env
  note: PenetrateEnv(bar=2) raises an error that is both ConfigError and TypeError
  python: |
    import mirl_env
    try:
        mirl_env.PenetrateEnv(bar=2)
    except Exception as exc:
        err = exc
    else:
        err = None
  expect: ok
  failed_at_base: true
  check: |
    assert isinstance(err, mirl_env.ConfigError), repr(err)
    assert isinstance(err, TypeError), repr(err)
    assert "unknown override 'bar'" in str(err)

- id: gym-make-unknown-config-field
  area: env
  note: gym.make(..., sensing__bogus=1), a section__field naming no field
  python: |
    import gymnasium as gym, mirl_env
    gym.make("mirl/Penetrate-Hallway-v2", sensing__bogus=1)
  expect: error
  raises: [TypeError]
  match: "no config field sensing\\.bogus"
  failed_at_base: true

- id: gym-make-vec-unknown-kwarg
  area: env
  note: gym.make_vec(..., vectorization_mode="vector_entry_point", frameskip=4)
  python: |
    import gymnasium as gym, mirl_env
    gym.make_vec("mirl/Penetrate-Hallway-v2", num_envs=2, vectorization_mode="vector_entry_point", frameskip=4)
  expect: error
  raises: [TypeError]
  match: "unknown override 'frameskip'"
  failed_at_base: true

# --- PettingZoo parallel env ----------------------------------------------------------------

- id: pz-reset-patrollers-count
  area: env
  note: 'parallel_env(map="hallway-v2").reset(options={"patrollers": [(0, 1, 0)]}) raised IndexError'
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patrollers": [(0, 1, 0)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\] needs 2 \\(row, col, heading\\) poses"
  failed_at_base: true

- id: pz-reset-options-list
  area: env
  note: parallel_env().reset(options=[1, 2])
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options=[1, 2])
  expect: error
  raises: [TypeError]
  match: "PatrolParallelEnv\\.reset: options must be None or a dict"
  failed_at_base: true

- id: pz-reset-options-unknown-key
  area: env
  note: 'parallel_env().reset(options={"patroler": ...}), a misspelt key, was ignored'
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patroler": [(0, 7, 1), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "unsupported reset options \\['patroler'\\]; the known ones are \\['patrollers'\\]"
  failed_at_base: true

- id: pz-reset-options-none-and-empty
  area: env
  note: parallel_env().reset(options=None) and options={} reset as without options
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    obs, _ = env.reset(seed=0)
    none, _ = env.reset(seed=0, options=None)
    empty, _ = env.reset(seed=0, options={})
  expect: ok
  failed_at_base: false
  check: |
    assert all((obs[a] == none[a]).all() and (obs[a] == empty[a]).all() for a in obs)

- id: pz-reset-pettingzoo-probe
  area: env
  note: 'parallel_env().reset(options={"options": 1}), the probe of PettingZoo''s api tests, is ignored'
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    obs, _ = env.reset(seed=0, options={"options": 1})
  expect: ok
  failed_at_base: false
  check: |
    assert set(obs) == set(env.possible_agents)

- id: pz-reset-pose-wrong-length
  area: env
  note: parallel_env().reset with a start pose of two numbers, (0, 7)
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patrollers": [(0, 7), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[0\\] must be a \\(row, col, heading\\) triple of ints"
  failed_at_base: true

- id: pz-reset-pose-out-of-map
  area: env
  note: parallel_env().reset with a start pose off the map, (0, 99, 1)
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 1), (0, 99, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[1\\] = \\(0, 99, 1\\): \\(0, 99\\) is outside the map"
  failed_at_base: true

- id: pz-reset-pose-in-wall
  area: env
  note: parallel_env().reset with a start pose inside a wall, (1, 2, 0)
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patrollers": [(1, 2, 0), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[0\\] = \\(1, 2, 0\\): \\(1, 2\\) is '#', not a cell patrollers may stand on"
  failed_at_base: true

- id: pz-reset-pose-non-int
  area: env
  note: parallel_env().reset with a float in a start pose, (0, 8.0, 1)
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 1), (0, 8.0, 1)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\]\\[1\\] must be a \\(row, col, heading\\) triple of ints"
  failed_at_base: true

- id: pz-step-before-reset
  area: env
  note: parallel_env().step(...) before any reset stepped an un-reset world
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.step(dict.fromkeys(env.possible_agents, 1))
  expect: error
  raises: [ResetNeeded]
  match: "step\\(\\) called before reset\\(\\); call reset\\(\\) first"
  failed_at_base: true

- id: pz-step-after-end
  area: env
  note: parallel_env().step after every agent was truncated
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2", max_steps=1)
    env.reset(seed=0, options={"patrollers": [(0, 7, 1), (0, 8, 1)]})
    env.step(dict.fromkeys(env.agents, 1))
    env.step(dict.fromkeys(env.possible_agents, 1))
  expect: error
  raises: [RuntimeError]
  match: "finished episode; call reset\\(\\) first"
  failed_at_base: false

- id: pz-step-bool
  area: env
  note: parallel_env().step with True as the subject's action was taken as action 1
  python: |
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(seed=0)
    actions = dict.fromkeys(env.agents, 1)
    actions["subject_0"] = True
    env.step(actions)
  expect: error
  raises: [ValueError]
  match: "invalid action True for subject_0"
  failed_at_base: true

- id: pz-step-np-int64
  area: env
  note: parallel_env().step with np.int64 actions still steps
  python: |
    import numpy as np
    import mirl_env
    env = mirl_env.parallel_env(map="hallway-v2")
    env.reset(seed=0)
    env.step({a: np.int64(1) for a in env.agents})
  expect: ok
  failed_at_base: false
  check: |
    assert env.world.t == 1

- id: pz-unknown-kwarg
  area: env
  note: mirl_env.parallel_env(foo=1) must be a TypeError as well as a ConfigError
  python: |
    import mirl_env
    mirl_env.parallel_env(foo=1)
  expect: error
  raises: [TypeError]
  match: "unknown override 'foo'"
  failed_at_base: true

# --- PettingZoo AEC env ---------------------------------------------------------------------

- id: aec-step-before-reset
  area: env
  note: mirl_env.env().step(1) before reset (the other envs' reset error, not PettingZoo's AssertionError)
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.step(1)
  expect: error
  raises: [ResetNeeded]
  match: "step\\(\\) called before reset\\(\\); call reset\\(\\) first"
  failed_at_base: true

- id: aec-step-after-end
  area: env
  note: mirl_env.env().step after every agent took its final step (PettingZoo itself only warns)
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2", max_steps=1)
    env.reset(seed=0)
    for agent in env.agent_iter():
        _, _, terminated, truncated, _ = env.last()
        env.step(None if terminated or truncated else 1)
    env.step(None)
  expect: error
  raises: [RuntimeError]
  match: "after every agent finished the episode; call reset\\(\\) first"
  failed_at_base: false

- id: aec-reset-options-list
  area: env
  note: mirl_env.env().reset(options=[1, 2])
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.reset(options=[1, 2])
  expect: error
  raises: [TypeError]
  match: "options must be None or a dict"
  failed_at_base: true

- id: aec-reset-patrollers-count
  area: env
  note: 'mirl_env.env().reset(options={"patrollers": [(0, 1, 0)]}) for two patrollers'
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.reset(options={"patrollers": [(0, 1, 0)]})
  expect: error
  raises: [ValueError]
  match: "options\\[.patrollers.\\] needs 2 \\(row, col, heading\\) poses"
  failed_at_base: true

- id: aec-reset-pettingzoo-probe
  area: env
  note: 'mirl_env.env().reset(options={"options": 1}), the probe of PettingZoo''s api test, is ignored'
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.reset(seed=0, options={"options": 1})
  expect: ok
  failed_at_base: false
  check: |
    assert env.agent_selection == "patroller_0"

- id: aec-step-bool
  area: env
  note: mirl_env.env().step(True) was taken as action 1
  python: |
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.reset(seed=0)
    env.step(True)
  expect: error
  raises: [ValueError]
  match: "invalid action True for patroller_0"
  failed_at_base: true

- id: aec-step-np-int64
  area: env
  note: mirl_env.env().step(np.int64(1)) still takes the turn
  python: |
    import numpy as np
    import mirl_env
    env = mirl_env.env(map="hallway-v2")
    env.reset(seed=0)
    env.step(np.int64(1))
  expect: ok
  failed_at_base: false
  check: |
    assert env.agent_selection == "patroller_1"

- id: aec-unknown-kwarg
  area: env
  note: mirl_env.env(foo=1) must be a TypeError as well as a ConfigError
  python: |
    import mirl_env
    mirl_env.env(foo=1)
  expect: error
  raises: [TypeError]
  match: "unknown override 'foo'"
  failed_at_base: true

# --- native vector env ----------------------------------------------------------------------

- id: vec-reset-options-list
  area: env
  note: PenetrateVectorEnv.reset(options=[1, 2]) raised dict()'s TypeError, not naming options
  python: |
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    env.reset(options=[1, 2])
  expect: error
  raises: [TypeError]
  match: "PenetrateVectorEnv\\.reset: options must be None or a dict"
  failed_at_base: true

- id: vec-reset-options-unknown-key
  area: env
  note: 'PenetrateVectorEnv.reset(options={"patrollers": ...}), a key of the single env'
  python: |
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    env.reset(options={"patrollers": [(0, 7, 1), (0, 8, 1)]})
  expect: error
  raises: [ValueError]
  match: "unsupported reset options \\['patrollers'\\].*reset_mask"
  failed_at_base: false

- id: vec-reset-options-none-and-empty
  area: env
  note: PenetrateVectorEnv.reset(options=None) and options={} reset as without options
  python: |
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    obs, _ = env.reset(seed=0)
    none, _ = env.reset(seed=0, options=None)
    empty, _ = env.reset(seed=0, options={})
  expect: ok
  failed_at_base: false
  check: |
    assert (obs == none).all() and (obs == empty).all()

- id: vec-step-before-reset
  area: env
  note: PenetrateVectorEnv.step before reset
  python: |
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    env.step([1, 1])
  expect: error
  raises: [RuntimeError]
  match: "reset\\(\\)"
  failed_at_base: false

- id: vec-step-bool-array
  area: env
  note: PenetrateVectorEnv.step(np.ones(2, dtype=bool))
  python: |
    import numpy as np
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    env.reset(seed=0)
    env.step(np.ones(2, dtype=bool))
  expect: error
  raises: [ValueError]
  match: "actions must be integers in 0\\.\\.4"
  failed_at_base: false

- id: vec-step-np-int64
  area: env
  note: PenetrateVectorEnv.step with an int64 array or a list of np.int64 still steps
  python: |
    import numpy as np
    from mirl_env import PenetrateVectorEnv
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2")
    env.reset(seed=0)
    env.step(np.array([1, 1], dtype=np.int64))
    *_, info = env.step([np.int64(1), np.int64(1)])
  expect: ok
  failed_at_base: false
  check: |
    assert info["t"].tolist() == [2, 2]

- id: vec-unknown-kwarg
  area: env
  note: PenetrateVectorEnv(num_envs=2, foo=1) must be a TypeError as well as a ConfigError
  python: |
    from mirl_env import PenetrateVectorEnv
    PenetrateVectorEnv(num_envs=2, foo=1)
  expect: error
  raises: [TypeError]
  match: "unknown override 'foo'"
  failed_at_base: true
