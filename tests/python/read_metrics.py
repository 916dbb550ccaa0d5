"""Scrapes an `ftcctl metrics` endpoint and parses it with the Prometheus client's own text parser.

Usage: read_metrics.py URL. Prints JSON: the response's content type and, per metric family, its
type and samples (name, labels, value). Exits 1 when the text does not parse.
"""
import json
import math
import sys
import urllib.request

from prometheus_client.parser import text_string_to_metric_families


def main() -> int:
    with urllib.request.urlopen(sys.argv[1], timeout=10) as response:
        content_type = response.headers.get("Content-Type", "")
        text = response.read().decode("utf-8")
    families = {}
    try:
        for family in text_string_to_metric_families(text):
            families[family.name] = {
                "type": family.type,
                "samples": [
                    {
                        "name": s.name,
                        "labels": s.labels,
                        "value": s.value if math.isfinite(s.value) else str(s.value),
                    }
                    for s in family.samples
                ],
            }
    except Exception as e:  # the parser's own complaint, for the test's message
        print(f"the metrics do not parse: {e}\n{text}", file=sys.stderr)
        return 1
    print(json.dumps({"content_type": content_type, "families": families}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
