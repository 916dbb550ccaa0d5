"""Reads an ftc recording that may have been cut short (its recorder killed) with MCAP's own
Python library, record by record (StreamReader: no summary needed), up to where the file ends.
Prints one JSON object: the messages per topic, the last cycle of each topic (a JSON channel's
from its messages' `cycle`, a raw one's from its frames' `k` where their layout schema places it),
the chunks read whole, and how the file ended ("footer" for a finished file, else the reader's
error).

    python3 read_truncated_mcap.py RUN/run.mcap.part
"""

import json
import struct
import sys

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk


def main(path: str) -> None:
    topics, encodings, layouts, cycle_at = {}, {}, {}, {}
    messages, last_cycle = {}, {}
    chunks, ended = 0, None
    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True)
        try:
            for record in reader.records:
                inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
                chunks += isinstance(record, Chunk)
                for r in inner:
                    if isinstance(r, Schema) and r.encoding == "ftc.repr_c.layout":
                        layouts[r.id] = json.loads(r.data)
                    elif isinstance(r, Channel):
                        topics[r.id], encodings[r.id] = r.topic, r.message_encoding
                        if "ftc_stream" not in r.metadata:  # a Foxglove topic: no cycle field
                            encodings[r.id] = "foxglove"
                        if r.schema_id in layouts:
                            k = next(f for f in layouts[r.schema_id]["fields"] if f["name"] == "k")
                            cycle_at[r.id] = k["offset"]
                    elif isinstance(r, Message):
                        topic = topics[r.channel_id]
                        messages[topic] = messages.get(topic, 0) + 1
                        if encodings[r.channel_id] == "json":
                            cycle = json.loads(r.data)["cycle"]
                        elif r.channel_id in cycle_at:
                            (cycle,) = struct.unpack_from("<Q", r.data, cycle_at[r.channel_id])
                        else:
                            continue
                        last_cycle[topic] = max(cycle, last_cycle.get(topic, -1))
                if isinstance(record, Footer):
                    ended = "footer"
        except McapError as e:
            ended = f"{type(e).__name__}: {e}"
    print(json.dumps({"messages": messages, "last_cycle": last_cycle, "chunks": chunks, "ended": ended}))


if __name__ == "__main__":
    main(sys.argv[1])
