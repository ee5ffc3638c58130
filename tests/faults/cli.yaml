# Inputs the `mirl` command line took silently (exit 0, a wrong or lossy result), run in-process
# by scripts/faults.py: numbers that are no numbers and the last line of a results table in
# `mirl sweep import`, the files a sweep spec names, and what `mirl fit` learns and scores from.
# tests/test_cli_faults.py holds the same cases as pytest tests. The results tables are made in
# `setup` from a copy of docs/results/time-limit-hallway-40/results.csv (base.csv: 24 columns,
# 720 rows); the logs are recorded by `mirl record` (hallway, observability 1, 30 steps).

# --- mirl sweep import: numbers ---------------------------------------------------------------------

- id: sweep-import-nan
  area: csv
  note: a results.csv with nan in a numeric column (observability) was imported
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    cells = lines[3].rstrip("\n").split(",")
    cells[lines[0].rstrip("\n").split(",").index("observability")] = "nan"
    open("results.csv", "w", encoding="utf-8").write("".join([*lines[:3], ",".join(cells) + "\n", *lines[4:6]]))
  cli: [sweep, import, results.csv, --out, store]
  expect: error
  match: "results\\.csv, line 4: observability 'nan' is not a finite number"
  failed_at_base: true

- id: sweep-import-inf
  area: csv
  note: a results.csv with inf in an accuracy column (lba_joint) was imported
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    cells = lines[2].rstrip("\n").split(",")
    cells[lines[0].rstrip("\n").split(",").index("lba_joint")] = "inf"
    open("results.csv", "w", encoding="utf-8").write("".join([*lines[:2], ",".join(cells) + "\n", *lines[3:6]]))
  cli: [sweep, import, results.csv, --out, store]
  expect: error
  match: "results\\.csv, line 3: lba_joint 'inf' is not a finite number"
  failed_at_base: true

- id: sweep-import-1e400
  area: csv
  note: a results.csv with 1e400 (a float's infinity) in a timing column (total_s) was imported
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    cells = lines[5].rstrip("\n").split(",")
    cells[lines[0].rstrip("\n").split(",").index("total_s")] = "1e400"
    open("results.csv", "w", encoding="utf-8").write("".join([*lines[:5], ",".join(cells) + "\n"]))
  cli: [sweep, import, results.csv, --out, store]
  expect: error
  match: "results\\.csv, line 6: total_s '1e400' is not a finite number"
  failed_at_base: true

- id: sweep-import-finite-spellings
  area: csv
  note: finite numbers of other spellings (1e-3, -0.0) are imported as they are
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    header = lines[0].rstrip("\n").split(",")
    a, b = lines[1].rstrip("\n").split(","), lines[2].rstrip("\n").split(",")
    a[header.index("total_s")], b[header.index("lba_joint")] = "1e-3", "-0.0"
    open("results.csv", "w", encoding="utf-8").write("".join([lines[0], ",".join(a) + "\n", ",".join(b) + "\n"]))
  cli: [sweep, import, results.csv, --out, store]
  expect: ok
  failed_at_base: false
  check: |
    from mirl_learn.experiments.results import read_results
    rows = read_results("store")
    if len(rows) != 2:
        raise AssertionError(f"lost: {len(rows)} of 2 rows imported")
    assert (rows[0]["total_s"], rows[1]["lba_joint"]) == ("1e-3", "-0.0"), rows

# --- mirl sweep import: the last line ---------------------------------------------------------------

- id: sweep-import-unterminated-last-row
  area: csv
  note: a complete last row without its newline (as many tools write) was dropped as torn
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    open("results.csv", "w", encoding="utf-8").write("".join(lines[:6]).removesuffix("\n"))
  cli: [sweep, import, results.csv, --out, store]
  expect: ok
  failed_at_base: true
  check: |
    from mirl_learn.experiments.results import read_results
    ids = [r["trial_id"] for r in read_results("store")]
    want = [line.split(",")[0] for line in open("base.csv", encoding="utf-8").read().splitlines()[1:6]]
    if ids != want:
        raise AssertionError(f"lost: imported {ids}, the table has {want}")

- id: sweep-import-torn-last-line
  area: csv
  note: a last line cut short mid-row (fewer fields than the header, no newline) was left out, exit 0
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    open("results.csv", "w", encoding="utf-8").write("".join(lines[:6]) + lines[6][:40])
  cli: [sweep, import, results.csv, --out, store]
  expect: error
  match: "results\\.csv, line 7: the last line is cut short \\(\\d+ fields, the header has 24.*--skip-torn-last-line"
  failed_at_base: true
  check: |
    import os
    assert not os.path.exists("store/results.sqlite"), "a store was made from a refused table"

- id: sweep-import-torn-mid-quote
  area: csv
  note: a last line cut short inside a quoted cell (no newline) was left out, exit 0
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    open("results.csv", "w", encoding="utf-8").write("".join(lines[:6]) + lines[6].split(",")[0] + ',"hallway')
  cli: [sweep, import, results.csv, --out, store]
  expect: error
  match: "results\\.csv, line 7: the last line is cut short \\(a quote opened on it is never closed"
  failed_at_base: true

- id: sweep-import-torn-last-line-skipped
  area: csv
  note: with --skip-torn-last-line the rows before a torn last line are imported, the line left out (the base did so unasked; it had no flag)
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    open("results.csv", "w", encoding="utf-8").write("".join(lines[:6]) + lines[6][:40])
  cli: [sweep, import, results.csv, --out, store, --skip-torn-last-line]
  expect: ok
  failed_at_base: true
  check: |
    from mirl_learn.experiments.results import read_results
    n = len(read_results("store"))
    if n != 5:
        raise AssertionError(f"lost: {n} of the 5 complete rows imported")

- id: sweep-import-stray-quote-not-skipped
  area: csv
  note: an unclosed quote on an earlier line swallowing complete rows is refused even with --skip-torn-last-line (new; the base refused it without)
  files:
    base.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  setup: |
    lines = open("base.csv", encoding="utf-8").read().splitlines(keepends=True)
    text = "".join([*lines[:3], 'x,"hallway,random\n', *lines[3:6]]).removesuffix("\n")
    open("results.csv", "w", encoding="utf-8").write(text)
  cli: [sweep, import, results.csv, --out, store, --skip-torn-last-line]
  expect: error
  match: "results\\.csv, line 4: not valid CSV"
  failed_at_base: true

- id: sweep-import-docs-table
  area: csv
  note: a table of docs/results imports whole
  files:
    results.csv: {copy: "docs/results/time-limit-hallway-40/results.csv"}
  cli: [sweep, import, results.csv, --out, store]
  expect: ok
  failed_at_base: false
  check: |
    from mirl_learn.experiments.results import read_results
    n = len(read_results("store"))
    if n != 720:
        raise AssertionError(f"lost: {n} of 720 rows imported")

# --- sweep specs: what they name ---------------------------------------------------------------------

- id: spec-unknown-config
  area: spec
  note: a spec naming a config that does not exist ran with every trial failed, exit 0
  files:
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [no-such-config]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [5]\n"
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: factors\\.config\\[0\\] 'no-such-config': no shipped config"
  failed_at_base: true
  check: |
    import os
    assert not os.path.exists("out"), "the refused sweep made its --out"

- id: spec-config-path-missing
  area: spec
  note: a spec naming a config path outside the working tree that does not exist ran with every trial failed
  files:
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [../outside/x.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [5]\n"
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: factors\\.config\\[0\\] '\\.\\./outside/x\\.yaml': \\.\\./outside/x\\.yaml: no such config file"
  failed_at_base: true

- id: spec-config-map-missing
  area: spec
  note: a spec naming a config whose map file does not exist ran with every trial failed
  files:
    c.yaml: "extends: hallway-v0\nmap: nowhere.txt\n"
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [c.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [5]\n"
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: factors\\.config\\[0\\] 'c\\.yaml': .*nowhere\\.txt: no such map file"
  failed_at_base: true

- id: spec-config-map-invalid
  area: spec
  note: a spec naming a config whose map does not load (an unknown character) ran with every trial failed
  files:
    bad.txt: "#####\n#S.G#\n##Z##\n"
    c.yaml: "extends: hallway-v0\nmap: bad.txt\n"
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [c.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [5]\n"
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: factors\\.config\\[0\\] 'c\\.yaml': its map does not load: bad\\.txt, line 3, column 3"
  failed_at_base: true

- id: spec-rl-model-missing
  area: spec
  note: a spec with method rl and a model directory that does not exist ran with every trial failed
  files:
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [hallway-v0]\n  method: [rl]\n  observability: [0.3]\n  observe_steps: [5]\nmethod_options:\n  rl: {model: models/missing}\n"
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: method_options\\.rl: cannot run at config 'hallway-v0', observability 0\\.3: models/missing/env\\.json: no such file"
  failed_at_base: true

- id: spec-rl-model-other-world
  area: rl
  note: a spec with an rl model trained for another observability than its points ran with every trial failed
  files:
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [hallway-v0]\n  method: [rl]\n  observability: [0.3]\n  observe_steps: [5]\nmethod_options:\n  rl: {model: models/full-view}\n"
  setup: |
    import json, os
    os.makedirs("models/full-view")
    open("models/full-view/model.zip", "w").write("a placeholder: the check reads env.json, a trial loads the model")
    from mirl_env.maps import load_map
    from mirl_env.world import resolve_config
    cfg = resolve_config(config="hallway-v0", observability=1.0)
    m = load_map(cfg.map)
    meta = {"format": "mirl-rl/1", "env_id": "mirl/Penetrate-Hallway-v0", "algo": "ppo", "map": m.name,
            "map_hash": m.hash, "observability": 1.0, "max_steps": cfg.max_steps}
    open("models/full-view/env.json", "w").write(json.dumps(meta))
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "spec\\.yaml: method_options\\.rl: cannot run at config 'hallway-v0', observability 0\\.3: model in models/full-view was trained on .*observability 1"
  failed_at_base: true

- id: spec-rl-model-fits
  area: rl
  note: a spec with an rl model directory trained for its world loads
  files:
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [hallway-v0]\n  method: [rl]\n  observability: [0.3]\n  observe_steps: [5]\nmethod_options:\n  rl: {model: models/fits}\n"
  setup: |
    import json, os
    os.makedirs("models/fits")
    open("models/fits/model.zip", "w").write("a placeholder: the check reads env.json, a trial loads the model")
    from mirl_env.maps import load_map
    from mirl_env.world import resolve_config
    cfg = resolve_config(config="hallway-v0", observability=0.3)
    m = load_map(cfg.map)
    meta = {"format": "mirl-rl/1", "env_id": "mirl/Penetrate-Hallway-v0", "algo": "ppo", "map": m.name,
            "map_hash": m.hash, "observability": 0.3, "max_steps": cfg.max_steps}
    open("models/fits/env.json", "w").write(json.dumps(meta))
  python: |
    from mirl_learn.experiments.sweep import load_spec
    spec = load_spec("spec.yaml")
    assert spec.method_options["rl"] == {"model": "models/fits"}
  expect: ok
  failed_at_base: false

- id: spec-config-path-relative-ok
  area: spec
  note: a config path from the working directory, with its map relative to the config, beside a shipped name, runs
  files:
    copy.txt: {copy: "configs/maps/hallway.txt"}
    spec.yaml: "name: s\nruns_per_point: 1\nfactors:\n  config: [hallway-v0, cfgs/own.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [5]\n"
  setup: |
    import os, shutil
    os.makedirs("cfgs")
    shutil.move("copy.txt", "cfgs/copy.txt")
    open("cfgs/own.yaml", "w").write("extends: hallway-v0\nmap: copy.txt\n")
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: ok
  failed_at_base: false
  check: |
    from mirl_learn.experiments.results import read_results
    rows = read_results("out")
    if sorted(r["config"] for r in rows) != ["cfgs/own.yaml", "hallway-v0"]:
        raise AssertionError(f"lost: the rows are {[r['config'] for r in rows]}")
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]

- id: run-sweep-unknown-config
  area: spec
  note: run_sweep on a spec made in code (not from a file) naming a missing config ran with its trials failed
  python: |
    from mirl_learn.experiments.sweep import SweepSpec, run_sweep
    spec = SweepSpec.model_validate({"name": "made", "runs_per_point": 1, "factors": {
        "config": ["hallway-v0", "gone.yaml"], "method": ["random"], "observability": [0.3], "observe_steps": [5]}})
    run_sweep(spec, "out", progress=False)
  expect: error
  raises: [SpecError]
  match: "sweep 'made': factors\\.config\\[1\\] 'gone\\.yaml': gone\\.yaml: no such config file"
  failed_at_base: true

# --- mirl fit -----------------------------------------------------------------------------------------

- id: fit-truth-in-a-wall
  area: log
  note: mirl fit scored against a log whose ground-truth pose lies in a wall
  setup: |
    import json
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
    records = [json.loads(line) for line in open("logs/episode-00000.jsonl")]
    records[8]["truth"]["poses"]["patroller_1"] = [0, 0, 0]
    open("bad.jsonl", "w").write("".join(json.dumps(r) + "\n" for r in records))
  cli: [fit, bad.jsonl, --method, maxent]
  expect: error
  match: "bad\\.jsonl, line 9: truth\\.poses\\.patroller_1 at t=7: \\[0, 0, 0\\] is not a patroller pose"
  failed_at_base: true

- id: fit-truth-off-the-map
  area: log
  note: mirl fit scored against a log whose ground-truth pose lies off the map
  setup: |
    import json
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
    records = [json.loads(line) for line in open("logs/episode-00000.jsonl")]
    records[1]["truth"]["poses"]["patroller_0"] = [500, 3, 1]
    open("bad.jsonl", "w").write("".join(json.dumps(r) + "\n" for r in records))
  cli: [fit, bad.jsonl, --method, maxent]
  expect: error
  match: "bad\\.jsonl, line 2: truth\\.poses\\.patroller_0 at t=0: \\[500, 3, 1\\].*\\(500, 3\\) is not a cell"
  failed_at_base: true

- id: fit-header-only-log
  area: log
  note: mirl fit on a log with a header and no step gave the prior weights, exit 0
  setup: |
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
    open("header.jsonl", "w").write(open("logs/episode-00000.jsonl").readline())
  cli: [fit, header.jsonl, --method, maxent]
  expect: error
  match: "header\\.jsonl: no step records, only the header: nothing to learn from"
  failed_at_base: true

- id: fit-steps-0
  area: cli
  note: mirl fit --steps 0 gave the prior weights, exit 0
  setup: |
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
  cli: [fit, logs/episode-00000.jsonl, --method, maxent, --steps, "0"]
  expect: error
  match: "--steps 0 leaves no step of the logs to learn from"
  failed_at_base: true

- id: fit-a-few-steps-ok
  area: log
  note: mirl fit on the first steps of a good log learns and scores
  setup: |
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
  cli: [fit, logs/episode-00000.jsonl, --method, maxent, --steps, "10"]
  expect: ok
  failed_at_base: false

- id: export-truth-in-a-wall-names-its-line
  area: export
  note: mirl export imitation refused ground truth in a wall but named line 1, not the step's line
  setup: |
    import json
    from mirl_learn.cli import main
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", "logs", "--quiet"]) == 0
    records = [json.loads(line) for line in open("logs/episode-00000.jsonl")]
    records[4]["truth"]["poses"]["patroller_0"] = [0, 0, 0]
    open("bad.jsonl", "w").write("".join(json.dumps(r) + "\n" for r in records))
  cli: [export, imitation, bad.jsonl, --out, out]
  expect: error
  match: "bad\\.jsonl, line 5: truth\\.poses\\.patroller_0 at t=3: \\[0, 0, 0\\]"
  failed_at_base: true
