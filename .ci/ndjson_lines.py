"""Each NDJSON line of a real series against the served spec's line schema (schemathesis has no
NDJSON reader, so this is the outside check of those lines).

    python .ci/ndjson_lines.py BASE_URL SIMULATION_ID

Validates every line of GET /v1/simulations/{id}/series (whole, and a window of one channel) with
a JSON Schema 2020-12 validator (the `jsonschema` package, installed beside schemathesis) and fails on the first
line that does not match, or when either stream lacks a kind of line (header, chunk, end). The
error line's branch is not reached here: the seeded simulation succeeds.
"""

import json
import sys
import urllib.request

import jsonschema


def get(url):
    with urllib.request.urlopen(url, timeout=30) as response:
        return response.read().decode()


def main(base, sim):
    spec = json.loads(get(f"{base}/openapi.json"))
    operation = spec["paths"]["/v1/simulations/{id}/series"]["get"]
    line_schema = operation["responses"]["200"]["content"]["application/x-ndjson"]["schema"]
    # The line schema's $refs point into the spec's components: validate inside the whole document.
    root = {"$schema": "https://json-schema.org/draft/2020-12/schema", "components": spec["components"], **line_schema}
    validator = jsonschema.Draft202012Validator(root)
    counts = []
    for query in ["", "?channels=accel_y&start_s=0.01&end_s=0.02"]:
        seen = {}
        body = get(f"{base}/v1/simulations/{sim}/series{query}")
        for number, text in enumerate(body.splitlines(), start=1):
            line = json.loads(text)
            errors = sorted(validator.iter_errors(line), key=lambda e: list(e.path))
            if errors:
                print(f"error: line {number} of series{query} violates the spec: {errors[0].message}", file=sys.stderr)
                print(f"  the line: {text[:300]}", file=sys.stderr)
                return 1
            seen[line["type"]] = seen.get(line["type"], 0) + 1
        missing = {"header", "chunk", "end"} - seen.keys()
        if missing:
            print(f"error: series{query} had no {', '.join(sorted(missing))} line: {seen}", file=sys.stderr)
            return 1
        counts.append(seen)
    print(f"== NDJSON lines valid against the spec: {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
