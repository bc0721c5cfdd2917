"""Reads an .rrd recording with the rerun SDK itself and prints what it holds, as JSON.

    python check_rrd.py FILE.rrd

For every entity path: the rows logged on the `frame` timeline and whether it has static data;
also the recordings in the file and their application id. reinbot's tests use it to check a
recording that `reinbot viz` wrote, with rerun-sdk 0.36.3 from PyPI.
"""

import collections
import json
import sys

import rerun as rr
from rerun.experimental import RrdReader


def main() -> None:
    path = sys.argv[1]
    reader = RrdReader(path)
    recordings = reader.recordings()
    rows = collections.Counter()
    static = set()
    for chunk in reader.stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        elif "frame" in chunk.timeline_names:
            rows[chunk.entity_path] += chunk.num_rows
    print(
        json.dumps(
            {
                "rerun_sdk": rr.__version__,
                "recordings": len(recordings),
                "application_id": [str(r.application_id) for r in recordings],
                "frame_rows": dict(sorted(rows.items())),
                "static": sorted(static),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
