"""Reads an ftc run.mcap with MCAP's own Python library (an independent reader): the summary,
the schemas, the channels, and one decoded JSON message per stream. Prints one JSON object.

    python3 read_mcap.py RUN/run.mcap
"""

import json
import sys

from mcap.reader import make_reader


def main(path: str) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            sys.exit(f"{path}: no summary section")
        stats = summary.statistics
        channels = {
            c.topic: {
                "message_encoding": c.message_encoding,
                "schema": summary.schemas[c.schema_id].name,
                "schema_encoding": summary.schemas[c.schema_id].encoding,
                "messages": stats.channel_message_counts.get(c.id, 0),
            }
            for c in summary.channels.values()
        }
        first = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            # The streams' JSON channels (the Foxglove topics have their own reader, foxglove_mcap.py).
            if channel.message_encoding == "json" and "ftc_stream" in channel.metadata and channel.topic not in first:
                # The JSON schema says what the message holds; check the message has its keys.
                wanted = set(json.loads(schema.data)["required"])
                decoded = json.loads(message.data)
                missing = sorted(wanted - decoded.keys())
                if missing:
                    sys.exit(f"{channel.topic}: message lacks {missing}")
                first[channel.topic] = {"log_time": message.log_time, "sequence": message.sequence, "data": decoded}
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    print(
        json.dumps(
            {
                "message_count": stats.message_count,
                "start": stats.message_start_time,
                "end": stats.message_end_time,
                "chunks": stats.chunk_count,
                "compression": sorted({c.compression for c in summary.chunk_indexes}),
                "channels": channels,
                "first": first,
                "metadata": metadata,
                "attachments": attachments,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
