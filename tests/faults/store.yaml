# Faults around a sweep's store (mirl_learn/experiments/store.py, mirl_learn/sweep), run in-process by
# scripts/faults.py. The faults that need a mount, a file size limit or a signal are in
# tests/test_store_faults.py.

- id: two-specs-one-out
  area: store
  note: a second sweep with another spec (another root seed) on the same --out is refused
  files:
    a.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
    b.yaml: "name: faults\nroot_seed: 8\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    from mirl_learn.cli import main
    assert main(["sweep", "a.yaml", "--out", "out", "--quiet"]) == 0
  cli: [sweep, b.yaml, --out, out, --quiet]
  expect: error
  match: "another sweep: spec\\.root_seed: 7 in the store, 8 now"
  failed_at_base: false
  check: |
    import sqlite3
    from mirl_learn.experiments.sweep import load_spec, trials
    ids = {r[0] for r in sqlite3.connect("out/results.sqlite").execute("SELECT trial_id FROM results")}
    if ids != {t.trial_id for t in trials(load_spec("a.yaml"))}:
        raise AssertionError(f"lost: the first sweep's rows are not all there, or others joined them: {ids}")

- id: three-specs-one-out
  area: store
  note: a third sweep with yet another spec (other factors) on an --out already refused once is refused too
  files:
    a.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
    b.yaml: "name: faults\nroot_seed: 8\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
    c.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3, 1.0]\n  observe_steps: [10]\n"
  setup: |
    from mirl_learn.cli import main
    assert main(["sweep", "a.yaml", "--out", "out", "--quiet"]) == 0
    assert main(["sweep", "b.yaml", "--out", "out", "--quiet"]) == 2
  cli: [sweep, c.yaml, --out, out, --quiet]
  expect: error
  match: "another sweep: spec\\.factors\\.observability"
  failed_at_base: false
  check: |
    import sqlite3
    from mirl_learn.experiments.sweep import load_spec, trials
    conn = sqlite3.connect("out/results.sqlite")
    ids = {r[0] for r in conn.execute("SELECT trial_id FROM results")}
    if ids != {t.trial_id for t in trials(load_spec("a.yaml"))}:
        raise AssertionError(f"lost: the first sweep's rows are not all there, or others joined them: {ids}")
    assert conn.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0

- id: more-runs-share-one-out
  area: store
  note: the same spec with more runs a point extends the sweep on its --out (one sweep, shared)
  files:
    a.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
    more.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 4\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    from mirl_learn.cli import main
    assert main(["sweep", "a.yaml", "--out", "out", "--quiet"]) == 0
  cli: [sweep, more.yaml, --out, out, --quiet]
  expect: ok
  failed_at_base: false
  check: |
    import sqlite3
    from mirl_learn.experiments.sweep import load_spec, trials
    conn = sqlite3.connect("out/results.sqlite")
    ids = {r[0] for r in conn.execute("SELECT trial_id FROM results")}
    first = {t.trial_id for t in trials(load_spec("a.yaml"))}
    if not first <= ids:
        raise AssertionError(f"lost: rows {sorted(first - ids)} of the first run")
    assert ids == {t.trial_id for t in trials(load_spec("more.yaml"))}
    assert {r[0] for r in conn.execute("SELECT attempts FROM attempts")} == {1}

- id: config-edited-between-runs
  area: store
  note: the sweep's config file edited after a partial first run; the rerun on the same --out is refused naming it
  files:
    base.yaml: {copy: "configs/hallway-v0.yaml"}
    hallway.txt: {copy: "configs/maps/hallway.txt"}
    mine.yaml: "extends: base.yaml\nname: mine\n"
    spec.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 4\nfactors:\n  config: [mine.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    from pathlib import Path
    from mirl_learn.cli import main
    base = Path("base.yaml")
    base.write_text(base.read_text().replace("map: hallway\n", "map: hallway.txt\n"))
    assert main(["sweep", "spec.yaml", "--out", "out", "--quiet", "--runs-per-point", "2"]) == 0
    Path("mine.yaml").write_text("extends: base.yaml\nname: mine\nmax_steps: 401\n")
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "another sweep: configs\\.mine\\.yaml\\.config_sha256: .*--force-identity"
  failed_at_base: false
  check: |
    import sqlite3
    assert sqlite3.connect("out/results.sqlite").execute("SELECT COUNT(*) FROM results").fetchone()[0] == 2, "lost: rows"

- id: extended-config-edited-between-runs
  area: store
  note: the config the sweep's config extends edited after a complete first run; the rerun is refused naming the config
  files:
    base.yaml: {copy: "configs/hallway-v0.yaml"}
    hallway.txt: {copy: "configs/maps/hallway.txt"}
    mine.yaml: "extends: base.yaml\nname: mine\n"
    spec.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [mine.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    from pathlib import Path
    from mirl_learn.cli import main
    base = Path("base.yaml")
    base.write_text(base.read_text().replace("map: hallway\n", "map: hallway.txt\n"))
    assert main(["sweep", "spec.yaml", "--out", "out", "--quiet"]) == 0
    base.write_text(base.read_text().replace("max_steps: 400", "max_steps: 399"))
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "another sweep: configs\\.mine\\.yaml\\.config_sha256"
  failed_at_base: false
  check: |
    import sqlite3
    assert sqlite3.connect("out/results.sqlite").execute("SELECT COUNT(*) FROM results").fetchone()[0] == 2, "lost: rows"

- id: map-edited-between-runs
  area: store
  note: the map file of the sweep's config edited after a partial first run; the rerun is refused naming its hash
  files:
    base.yaml: {copy: "configs/hallway-v0.yaml"}
    hallway.txt: {copy: "configs/maps/hallway.txt"}
    spec.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 4\nfactors:\n  config: [base.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    from pathlib import Path
    from mirl_learn.cli import main
    base = Path("base.yaml")
    base.write_text(base.read_text().replace("map: hallway\n", "map: hallway.txt\n"))
    assert main(["sweep", "spec.yaml", "--out", "out", "--quiet", "--runs-per-point", "2"]) == 0
    grid = Path("hallway.txt")
    grid.write_text(grid.read_text().replace("#.#rrrrr#\n#.#rrrrr#\n#.rr", "#.#rrrrr#\n#.##rrrr#\n#.rr", 1))
  cli: [sweep, spec.yaml, --out, out, --quiet]
  expect: error
  match: "another sweep: configs\\.base\\.yaml\\.map_hash"
  failed_at_base: false
  check: |
    import sqlite3
    assert sqlite3.connect("out/results.sqlite").execute("SELECT COUNT(*) FROM results").fetchone()[0] == 2, "lost: rows"

- id: config-edited-between-runs-forced
  area: store
  note: --force-identity after the config was edited goes on, keeping the first run's rows, each trial once
  files:
    base.yaml: {copy: "configs/hallway-v0.yaml"}
    hallway.txt: {copy: "configs/maps/hallway.txt"}
    mine.yaml: "extends: base.yaml\nname: mine\n"
    spec.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 4\nfactors:\n  config: [mine.yaml]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
  setup: |
    import json, sqlite3
    from pathlib import Path
    from mirl_learn.cli import main
    base = Path("base.yaml")
    base.write_text(base.read_text().replace("map: hallway\n", "map: hallway.txt\n"))
    assert main(["sweep", "spec.yaml", "--out", "out", "--quiet", "--runs-per-point", "2"]) == 0
    rows = sqlite3.connect("out/results.sqlite").execute("SELECT * FROM results ORDER BY trial_id").fetchall()
    Path("first.json").write_text(json.dumps(rows))
    Path("mine.yaml").write_text("extends: base.yaml\nname: mine\nmax_steps: 401\n")
  cli: [sweep, spec.yaml, --out, out, --quiet, --force-identity]
  expect: ok
  failed_at_base: false
  check: |
    import json, sqlite3
    conn = sqlite3.connect("out/results.sqlite")
    first = json.loads(open("first.json").read())
    now = {r[0]: list(r) for r in conn.execute("SELECT * FROM results")}
    lost = [r[0] for r in first if now.get(r[0]) != r]
    if lost:
        raise AssertionError(f"lost: rows {lost} of the first run")
    assert len(now) == 4
    assert {r[0] for r in conn.execute("SELECT attempts FROM attempts")} == {1}

- id: out-inside-a-file
  area: store
  note: an --out whose parent is a file is a one-line error naming the directory
  files:
    spec.yaml: "name: faults\nroot_seed: 7\nruns_per_point: 2\nfactors:\n  config: [hallway-v0]\n  method: [random]\n  observability: [0.3]\n  observe_steps: [10]\n"
    afile: "not a directory\n"
  cli: [sweep, spec.yaml, --out, afile/out, --quiet]
  expect: error
  match: "afile.*not a directory|not a directory.*afile"
  failed_at_base: false
  check: |
    from pathlib import Path
    assert Path("afile").read_text() == "not a directory\n"
