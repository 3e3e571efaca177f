"""Read a shearbox MCAP log with the official Python `mcap` package, independently of shearbox.

Usage: read_log.py LOG SCENE_UPDATE_SCHEMA_JSON
Prints one JSON object: per topic its schema name and encodings and message count (from the
summary section, and counted by reading), the last /state and every /collisions message
decoded from their schemas' byte layouts, and how many /scene and /observables messages validate against their JSON schemas.
"""

import json
import struct
import sys

import jsonschema
from mcap.reader import make_reader


def decode_state(data):
    """The physical part of a shearbox.State message (layout in its schema text)."""
    magic, version, t, delta, side, shear, collisions, events, n = struct.unpack_from(
        "<4sIddddQQQ", data, 0
    )
    assert magic == b"SBST", magic
    values = struct.unpack_from("<%dd" % (6 * n), data, 64)
    return {
        "version": version,
        "t": t,
        "offset": delta,
        "box_side": side,
        "shear_rate": shear,
        "collisions": collisions,
        "events": events,
        "particles": [list(values[6 * p : 6 * p + 6]) for p in range(n)],
    }


def decode_collision(data):
    """A shearbox.Collision message (layout version 2 in its schema text)."""
    assert len(data) == 52, len(data)
    t, i, j, dpx, dpy, dpz, nx, ny, nz = struct.unpack("<dII3d3i", data)
    return {"t": t, "i": i, "j": j, "dp": [dpx, dpy, dpz], "image": [nx, ny, nz]}


def main(path, scene_schema_path):
    with open(scene_schema_path) as f:
        scene_schema = json.load(f)
    scene_validator = jsonschema.validators.validator_for(scene_schema)(scene_schema)
    out = {"topics": {}, "summary_counts": {}, "scene_valid": 0, "observables_valid": 0}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for cid, channel in summary.channels.items():
            schema = summary.schemas[channel.schema_id]
            out["topics"][channel.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "messages": 0,
            }
            count = summary.statistics.channel_message_counts.get(cid, 0)
            out["summary_counts"][channel.topic] = count
        observables_validator = None
        last_state = None
        collisions = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = out["topics"][channel.topic]
            topic["messages"] += 1
            if channel.topic == "/state":
                last_state = message.data
            elif channel.topic == "/collisions":
                assert "layout version 2" in schema.data.decode(), schema.data
                collisions.append(decode_collision(message.data))
            elif channel.topic == "/scene":
                scene_validator.validate(json.loads(message.data))
                out["scene_valid"] += 1
            elif channel.topic == "/observables":
                if observables_validator is None:
                    text = json.loads(schema.data)
                    observables_validator = jsonschema.validators.validator_for(text)(text)
                observables_validator.validate(json.loads(message.data))
                out["observables_valid"] += 1
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    out["last_state"] = decode_state(last_state)
    out["collisions"] = collisions
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
