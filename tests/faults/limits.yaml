# Regression cases for the readers' limits: nesting depth (YAML, JSON), the length of an
# extends chain, regular files only, a damaged store meta table, a log without its end
# record; each beside a near-legitimate neighbour that must keep working.

# --- YAML nesting: configs ---------------------------------------------------------------

- id: config-nested-4000
  area: config
  note: a YAML config nested 4,000 lists deep
  files:
    deep.yaml: {python: "'a: ' + '[' * 4000 + ']' * 4000 + '\\n'"}
  cli: [demo, --config, deep.yaml, --no-gif, --out, out]
  expect: error
  match: "deep\\.yaml, line 1, column \\d+: lists and mappings nested deeper than 100 levels"
  failed_at_base: true

- id: config-nested-mappings-4000
  area: config
  note: a YAML config nested 4,000 flow mappings deep
  files:
    deep.yaml: {python: "'a: ' + '{b: ' * 4000 + '1' + '}' * 4000 + '\\n'"}
  cli: [demo, --config, deep.yaml, --no-gif, --out, out]
  expect: error
  match: "deep\\.yaml, line 1, column \\d+: .*nested deeper than 100 levels"
  failed_at_base: true

- id: config-nested-block-mappings-150
  area: config
  note: a YAML config of 150 block mappings, each indented one more than the last
  files:
    deep.yaml: {python: "''.join(' ' * i + 'k%d:\\n' % i for i in range(150))"}
  python: |
    from mirl_env.config import load_config
    load_config("deep.yaml")
  expect: error
  raises: [ConfigError]
  match: "deep\\.yaml, line 101, column 101: .*nested deeper than 100 levels"
  failed_at_base: true

- id: yaml-nested-100-ok
  area: config
  note: YAML nested exactly 100 levels (the limit) still loads
  python: |
    from mirl_env.files import load_strict_yaml
    data = load_strict_yaml("[" * 100 + "]" * 100, what="a test")
    for _ in range(99):
        data = data[0]
    assert data == [], data
  expect: ok
  failed_at_base: false

- id: config-shipped-ok
  area: config
  note: a config that extends a shipped one, with a nested mapping, still loads
  files:
    mine.yaml: "extends: hallway-v2\nname: mine\nsensing: {observability: 0.5}\n"
  cli: [demo, --config, mine.yaml, --no-gif, --out, out, --json]
  expect: ok
  failed_at_base: false
  check: |
    import json
    from pathlib import Path
    assert Path("out/episode.jsonl").is_file(), "lost: no episode log"
    header = json.loads(Path("out/episode.jsonl").read_text().splitlines()[0])
    assert header["config"]["name"] == "mine", header["config"]["name"]
    assert header["observability"] == 0.5, header["observability"]

# --- extends chains ----------------------------------------------------------------------

- id: config-extends-chain-1500
  area: config
  note: a config at the head of a 1,500-link extends chain
  python: |
    from pathlib import Path
    from mirl_env.config import load_config
    for i in range(1500):
        Path(f"c{i}.yaml").write_text(f"extends: c{i + 1}.yaml\n" if i < 1499 else "extends: hallway-v2\n")
    load_config("c0.yaml")
  expect: error
  raises: [ConfigError]
  match: "c31\\.yaml: extends: a chain of more than 32 configs \\(mirl_env\\.config\\.MAX_EXTENDS\\), starting at .*c0\\.yaml"
  failed_at_base: true

- id: config-extends-chain-33
  area: config
  note: an extends chain of 33 configs, one beyond the limit (31 of ours, then hallway-v2 and hallway-v1)
  python: |
    from pathlib import Path
    from mirl_env.config import load_config
    for i in range(31):
        Path(f"c{i}.yaml").write_text(f"extends: c{i + 1}.yaml\n" if i < 30 else "extends: hallway-v2\n")
    load_config("c0.yaml")
  expect: error
  raises: [ConfigError]
  match: "hallway-v2\\.yaml: extends: a chain of more than 32 configs"
  failed_at_base: true

- id: config-extends-chain-32-ok
  area: config
  note: an extends chain of 32 configs (the limit) still loads, the fields merged down the chain
  python: |
    from pathlib import Path
    from mirl_env.config import load_config
    for i in range(30):  # then the shipped hallway-v2 and the hallway-v1 it extends
        base = f"c{i + 1}.yaml" if i < 29 else "hallway-v2"
        Path(f"c{i}.yaml").write_text(f"extends: {base}\n" + ("name: chained\n" if i == 0 else ""))
    Path("c29.yaml").write_text("extends: hallway-v2\nmax_steps: 77\n")
    cfg = load_config("c0.yaml")
    assert cfg.name == "chained", cfg.name
    assert cfg.max_steps == 77, cfg.max_steps
    assert cfg.sensing.moving_view, "lost: hallway-v2's moving view"
  expect: ok
  failed_at_base: false

# --- YAML nesting: sweep specs -----------------------------------------------------------

- id: spec-nested-4000
  area: spec
  note: a sweep spec nested 4,000 lists deep, far under the 1 MB size limit
  files:
    deep.yaml: {python: "'name: deep\\nx: ' + '[' * 4000 + ']' * 4000 + '\\n'"}
  cli: [sweep, deep.yaml, --out, out]
  expect: error
  match: "deep\\.yaml, line 2, column \\d+: lists and mappings nested deeper than 100 levels"
  failed_at_base: true

- id: spec-nested-mappings-5000
  area: spec
  note: a sweep spec nested 5,000 flow mappings deep
  files:
    deep.yaml: {python: "'factors: ' + '{a: ' * 5000 + '1' + '}' * 5000 + '\\n'"}
  cli: [sweep, deep.yaml, --out, out]
  expect: error
  match: "deep\\.yaml, line 1, column \\d+: .*nested deeper than 100 levels"
  failed_at_base: true

- id: spec-brackets-in-a-string-ok
  area: spec
  note: a sweep spec whose name is 150 brackets in quotes (text, not nesting) still loads
  files:
    spec.yaml: {python: "\"name: '\" + '[' * 150 + \"'\\nruns_per_point: 1\\nfactors:\\n  config: [hallway-v2]\\n  method: [random]\\n  observability: [0.14]\\n  observe_steps: [5]\\n\""}
  python: |
    from mirl_learn.experiments.sweep import load_spec
    spec = load_spec("spec.yaml")
    assert spec.name == "[" * 150, spec.name[:20]
  expect: ok
  failed_at_base: false

- id: spec-shipped-ok
  area: spec
  note: every shipped sweep spec still loads (from the repository root, where their model paths start)
  python: |
    import os
    from mirl_env.maps import config_dir
    from mirl_learn.experiments.sweep import load_spec
    os.chdir(config_dir().parent)
    specs = sorted((config_dir() / "sweeps").glob("*.yaml"))
    assert specs, "no shipped specs found"
    for path in specs:
        load_spec(path)
  expect: ok
  failed_at_base: false

# --- JSON nesting: episode logs ----------------------------------------------------------

- id: log-line-nested-100000
  area: log
  note: an episode log whose first line is 100,000 opening brackets
  files:
    deep.jsonl: {python: "'[' * 100000 + '\\n'"}
  cli: [fit, deep.jsonl]
  expect: error
  match: "deep\\.jsonl, line 1: arrays and objects nested deeper than 100 levels"
  failed_at_base: true

- id: log-step-nested-5000
  area: log
  note: a valid log header, then a step line with a value nested 5,000 deep
  files:
    deep.jsonl: {python: "'{\"type\": \"header\", \"format\": \"mirl-episode-log\", \"version\": 1}\\n{\"type\": \"step\", \"t\": 0, \"x\": ' + '[' * 5000 + ']' * 5000 + '}\\n'"}
  python: |
    from mirl_env.logs import read_episode_log
    read_episode_log("deep.jsonl")
  expect: error
  raises: [LogError]
  match: "deep\\.jsonl, line 2: arrays and objects nested deeper than 100 levels"
  failed_at_base: true

- id: log-brackets-in-strings-ok
  area: log
  note: a log whose end info holds 100,000 brackets inside a string (text, not nesting) still reads
  python: |
    from mirl_env.logs import read_episode_log, write_episode_log
    header = dict(map_name="m", map_hash="0123456789abcdef", config={"a": [[1]]}, seed=1,
                  agents=["patroller_0"], visible_cells=[[0, 0]])
    steps = [{"t": t, "subject": [1, 1, 0], "seen": {"patroller_0": None}} for t in range(3)]
    write_episode_log("ep.jsonl", steps=steps, end={"t": 2, "outcome": "goal", "info": {"note": "[" * 100000}},
                      **header)
    log = read_episode_log("ep.jsonl")
    assert log.n_steps == 3, log.n_steps
    assert log.end_info == {"note": "[" * 100000}, "lost: the end info"
  expect: ok
  failed_at_base: false

# --- a log without its end record --------------------------------------------------------

- id: log-without-end-warns
  area: log
  note: a log without its end record reads, with a warning that names the file
  python: |
    import warnings
    from mirl_env.logs import read_episode_log, write_episode_log
    header = dict(map_name="m", map_hash="0123456789abcdef", config={}, seed=1,
                  agents=["patroller_0"], visible_cells=[[0, 0]])
    steps = [{"t": t, "subject": [1, 1, 0], "seen": {"patroller_0": [0, t, 1]}} for t in range(4)]
    write_episode_log("ep.jsonl", steps=steps, end=None, **header)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_episode_log("ep.jsonl")
    assert log.n_steps == 4, f"lost: {log.n_steps} steps of 4"
    assert log.outcome is None, log.outcome
    said = [str(w.message) for w in caught]
    assert any("ep.jsonl: no end record after line 5" in m for m in said), said
  expect: ok
  failed_at_base: true

- id: log-with-end-no-warning-ok
  area: log
  note: a complete log reads without any warning
  python: |
    import warnings
    from mirl_env.logs import read_episode_log, write_episode_log
    header = dict(map_name="m", map_hash="0123456789abcdef", config={}, seed=1,
                  agents=["patroller_0"], visible_cells=[[0, 0]])
    steps = [{"t": t, "subject": [1, 1, 0], "seen": {"patroller_0": None}} for t in range(2)]
    write_episode_log("ep.jsonl", steps=steps, end={"t": 1, "outcome": "timeout"}, **header)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_episode_log("ep.jsonl")
    assert log.outcome == "timeout", log.outcome
  expect: ok
  failed_at_base: false

# --- regular files only ------------------------------------------------------------------

- id: config-fifo
  area: config
  note: a FIFO given as the config
  files:
    pipe.yaml: {fifo: true}
  cli: [demo, --config, ./pipe.yaml, --no-gif, --out, out]
  expect: error
  match: "pipe\\.yaml: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: config-dev-zero
  area: config
  note: /dev/zero given as the config
  cli: [demo, --config, /dev/zero, --no-gif, --out, out]
  expect: error
  match: "/dev/zero: not a regular file \\(a character device\\)"
  failed_at_base: true

- id: config-extends-fifo
  area: config
  note: a config that extends a FIFO
  files:
    mine.yaml: "extends: pipe.yaml\n"
    pipe.yaml: {fifo: true}
  cli: [demo, --config, mine.yaml, --no-gif, --out, out]
  expect: error
  match: "pipe\\.yaml: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: map-fifo
  area: map
  note: a config whose map is a FIFO
  files:
    mine.yaml: "extends: hallway-v2\nmap: pipe.txt\n"
    pipe.txt: {fifo: true}
  cli: [demo, --config, mine.yaml, --no-gif, --out, out]
  expect: error
  match: "pipe\\.txt: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: map-dev-zero
  area: map
  note: /dev/zero given as a map
  python: |
    from mirl_env.maps import load_map
    load_map("/dev/zero")
  expect: error
  raises: [MapError]
  match: "/dev/zero: not a regular file \\(a character device\\)"
  failed_at_base: true

- id: map-file-ok
  area: map
  note: a copy of the shipped hallway map, given as a path, still loads
  python: |
    import shutil
    from mirl_env.maps import config_dir, load_map
    shutil.copy(config_dir() / "maps" / "hallway.txt", "copy.txt")
    assert load_map("copy.txt").hash == load_map("hallway").hash
  expect: ok
  failed_at_base: false

- id: spec-fifo
  area: spec
  note: a FIFO given as the sweep spec
  files:
    pipe.yaml: {fifo: true}
  cli: [sweep, pipe.yaml, --out, out]
  expect: error
  match: "pipe\\.yaml: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: spec-dev-zero
  area: spec
  note: /dev/zero given as the sweep spec
  cli: [sweep, /dev/zero, --out, out]
  expect: error
  match: "/dev/zero: not a regular file \\(a character device\\)"
  failed_at_base: true

- id: log-fifo
  area: log
  note: a FIFO given as an episode log
  files:
    pipe.jsonl: {fifo: true}
  cli: [fit, pipe.jsonl]
  expect: error
  match: "pipe\\.jsonl: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: log-dev-zero
  area: log
  note: /dev/zero given as an episode log
  cli: [fit, /dev/zero]
  expect: error
  match: "/dev/zero: not a regular file \\(a character device\\)"
  failed_at_base: true

- id: log-directory-of-logs-fifo
  area: log
  note: a FIFO named *.jsonl in a directory given to mirl export imitation
  files:
    logs/pipe.jsonl: {fifo: true}
  cli: [export, imitation, logs, --out, out]
  expect: error
  match: "logs: a directory without episode logs"
  failed_at_base: false

- id: csv-fifo
  area: csv
  note: a FIFO given as a results table
  files:
    pipe.csv: {fifo: true}
  python: |
    from mirl_learn.experiments.results import parse_results_csv
    parse_results_csv("pipe.csv")
  expect: error
  raises: [UsageError]
  match: "pipe\\.csv: not a regular file \\(a FIFO\\)"
  failed_at_base: true

- id: csv-dev-zero
  area: csv
  note: /dev/zero given as a results table
  python: |
    from mirl_learn.experiments.results import parse_results_csv
    parse_results_csv("/dev/zero")
  expect: error
  raises: [UsageError]
  match: "/dev/zero: not a regular file \\(a character device\\)"
  failed_at_base: true

- id: csv-regular-ok
  area: csv
  note: a results table written by mirl still parses
  python: |
    from mirl_learn.experiments.results import parse_results_csv, result_columns, write_csv
    columns = result_columns(["patroller_0", "patroller_1"])
    write_csv("r.csv", columns, [])
    header, rows, torn = parse_results_csv("r.csv")
    assert header == columns, header
    assert rows == [] and torn is None, (rows, torn)
  expect: ok
  failed_at_base: false

- id: store-fifo
  area: store
  note: a FIFO in the place of a sweep's results.sqlite
  files:
    sweep/results.sqlite: {fifo: true}
  cli: [sweep, export, sweep]
  expect: error
  match: "results\\.sqlite: not a regular file"
  failed_at_base: true

# --- the store's meta table --------------------------------------------------------------

- id: store-meta-columns-not-json
  area: store
  note: a sweep store whose meta 'columns' value is not JSON, exported
  python: |
    import sqlite3
    from mirl_learn.experiments.results import result_columns
    from mirl_learn.experiments.store import create_store
    from mirl_learn.experiments.sweep import export_results
    create_store("sweep", result_columns(["patroller_0", "patroller_1"]), {"spec": 1}).close()
    conn = sqlite3.connect("sweep/results.sqlite")
    conn.execute("UPDATE meta SET value = 'not json' WHERE key = 'columns'")
    conn.commit()
    conn.close()
    export_results("sweep")
  expect: error
  raises: [UsageError]
  match: "results\\.sqlite: meta 'columns' is not valid JSON"
  failed_at_base: true

- id: store-meta-identity-not-json-sweep
  area: store
  note: a sweep store whose meta 'identity' value is not JSON, opened by run_sweep (what `mirl sweep` runs)
  python: |
    import sqlite3
    from pathlib import Path
    from mirl_learn.experiments.results import result_columns
    from mirl_learn.experiments.store import create_store
    create_store("sweep", result_columns(["patroller_0", "patroller_1"]), {"spec": 1}).close()
    conn = sqlite3.connect("sweep/results.sqlite")
    conn.execute("UPDATE meta SET value = '{oops' WHERE key = 'identity'")
    conn.commit()
    conn.close()
    Path("spec.yaml").write_text(
        "name: tiny\nruns_per_point: 1\nfactors:\n  config: [hallway-v2]\n  method: [random]\n"
        "  observability: [0.14]\n  observe_steps: [5]\n"
    )
    from mirl_learn.experiments.sweep import load_spec, run_sweep
    run_sweep(load_spec("spec.yaml"), "sweep", progress=False)
  expect: error
  raises: [UsageError]
  match: "results\\.sqlite: meta 'identity' is not valid JSON"
  failed_at_base: true

- id: store-meta-identity-nested-3000
  area: store
  note: a sweep store whose meta 'identity' value is JSON nested 3,000 deep
  python: |
    import sqlite3
    from mirl_learn.experiments.results import result_columns
    from mirl_learn.experiments.store import create_store, open_store
    create_store("sweep", result_columns(["patroller_0", "patroller_1"]), {"spec": 1}).close()
    conn = sqlite3.connect("sweep/results.sqlite")
    conn.execute("UPDATE meta SET value = ? WHERE key = 'identity'", ("[" * 3000 + "]" * 3000,))
    conn.commit()
    conn.close()
    open_store("sweep", readonly=True)
  expect: error
  raises: [UsageError]
  match: "results\\.sqlite: meta 'identity' nests deeper than 100 levels"
  failed_at_base: true

- id: store-meta-ok
  area: store
  note: a sound store whose identity nests a few levels still exports its rows
  python: |
    from pathlib import Path
    from mirl_learn.experiments.results import result_columns
    from mirl_learn.experiments.store import Owner, create_store
    from mirl_learn.experiments.sweep import export_results
    columns = result_columns(["patroller_0", "patroller_1"])
    with create_store("sweep", columns, {"spec": {"factors": {"a": [[1, 2]]}}}) as store:
        store.put(dict.fromkeys(columns, "") | {"trial_id": "t1", "outcome": "goal"}, Owner.this_process())
    out = export_results("sweep")
    assert out["rows"] == 1, f"lost: {out['rows']} rows of 1"
    assert Path("sweep/results.csv").read_text().splitlines()[1].startswith("t1,"), "lost: the row"
  expect: ok
  failed_at_base: false

# --- JSON on the command line ------------------------------------------------------------

- id: cli-json-option-nested-40000
  area: cli
  note: train-rl's --algo-kwargs given JSON nested 40,000 deep (argparse's usage error)
  python: |
    from mirl_learn.cli.types import json_object
    json_object('{"a": ' + "[" * 40000 + "]" * 40000 + "}")
  expect: error
  raises: [ArgumentTypeError]
  match: "nested at most 100 levels deep"
  failed_at_base: true
