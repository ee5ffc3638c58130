# Model directories are untrusted (docs/threat-model.md): nothing in them may run code.
- id: rl-model-repeated-data-member
  area: rl
  note: a model.zip whose second member named data carries a pickled payload (zipfile and SB3 read the last)
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "repeated-data")
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "appear more than once"
  failed_at_base: true
- id: rl-model-prepended-bytes
  area: rl
  note: bytes before the archive's first member
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "prepended")
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "before its first member"
  failed_at_base: false
- id: rl-model-dot-slash-data
  area: rl
  note: the payload in a member ./data beside the real data
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "dot-slash")
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "unexpected members"
  failed_at_base: false
- id: rl-model-clean-loads
  area: rl
  note: an untrained but well-formed model runs a trial
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "clean")
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif, --json]
  expect: ok
  check: |
    import json
    assert json.loads(stdout)["outcome"] in ("goal", "detected", "timeout"), stdout[:200]
- id: rl-env-json-wrappers-int
  area: rl
  note: env.json with an int where the wrappers object belongs
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "clean", wrappers=5)
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "wrappers must be null or an object"
  failed_at_base: true
- id: rl-env-json-stack-frames-string
  area: rl
  note: env.json with a string for the stack's frame count
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "clean", wrappers={"stack": {"frames": "8", "stride": 1}})
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "wrappers.stack.frames"
  failed_at_base: false
- id: rl-env-json-env-id-tampered
  area: rl
  note: env.json's env id edited to the office while its identity says the hallway
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "clean", env_id="mirl/Penetrate-Office-v2")
  python: |
    from mirl_learn.bridges.rl import make_eval_env
    make_eval_env("model")
  expect: error
  raises: [UsageError]
  match: "trained on map 'hallway'"
  failed_at_base: true
- id: rl-env-json-not-json
  area: rl
  note: env.json that is not JSON
  files:
    model/env.json: "{not json"
    model/model.zip: "x"
  cli: [penetrate, --method, rl, --model, model, --out, run, --no-gif]
  expect: error
  match: "not valid JSON"
- id: rl-env-json-a-list
  area: rl
  note: env.json holding a JSON list
  files:
    model/env.json: "[1, 2]"
    model/model.zip: "x"
  cli: [penetrate, --method, rl, --model, model, --out, run, --no-gif]
  expect: error
  match: "expected a JSON object"
  failed_at_base: false
- id: rl-model-zip-not-a-zip
  area: rl
  note: model.zip that is not a zip
  setup: |
    from fault_helpers import model_dir
    model_dir("model", marker, "clean")
    open("model/model.zip", "wb").write(b"PK not really")
  cli: [penetrate, --method, rl, --model, model, --observability, "0.5", --observe-steps, "5", --out, run, --no-gif]
  expect: error
  match: "not a readable zip file"
- id: rl-env-json-fifo
  area: rl
  note: env.json that is a FIFO (reading it would block)
  files:
    model/env.json: {fifo: true}
    model/model.zip: "x"
  cli: [penetrate, --method, rl, --model, model, --out, run, --no-gif]
  expect: error
  match: "not a regular file"
  timeout: 20
  failed_at_base: true
- id: rl-model-missing-directory
  area: rl
  note: --model names a directory that does not exist
  cli: [penetrate, --method, rl, --model, nowhere, --out, run, --no-gif]
  expect: error
  match: "nowhere"
