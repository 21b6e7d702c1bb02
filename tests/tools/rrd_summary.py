"""Reads a rerun recording with the rerun SDK (an independent reader of beadmill's .rrd files)
and prints what the tests check, as JSON: the entity paths, the logged steps, and the number of
bead points at each step.

    python rrd_summary.py FILE.rrd
"""
import json
import sys

from rerun.experimental import RrdReader


def main(path):
    store = RrdReader(path).stream().collect()
    table = store.reader(index="step").to_arrow_table()
    columns = list(table.column_names)
    entities = sorted({c.split(":")[0] for c in columns if c.startswith("/")})
    steps = [s for s in table.column("step").to_pylist() if s is not None]
    positions = table.column("/world/beads:Points3D:positions").to_pylist()
    points = [len(p) for p in positions if p is not None]
    static = store.reader(index=None).to_arrow_table()
    static_entities = sorted({c.split(":")[0] for c in static.column_names if c.startswith("/")})
    print(json.dumps({
        "entities": entities,
        "static_entities": static_entities,
        "steps": steps,
        "points": points,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
