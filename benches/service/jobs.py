#!/usr/bin/env python3
"""Submits a batch of jobs to a running beltrami service at once and waits for them.

    jobs.py ADDR COUNT SPEC.json IDS_OUT [--timeout S]

Posts COUNT copies of SPEC.json to POST /v1/jobs from 32 threads, writes the
job ids to IDS_OUT (one a line), waits (one GET /v1/jobs?status=… list a
quarter-second) until every job has succeeded, and prints one JSON line:
jobs, seconds from the first job's creation to the last one's finish (the
server's own timestamps), jobs per second, how long submitting took, and how
many workers were busy on average (the jobs' running times, started to
finished, over that span).
Standard library only.
"""

import concurrent.futures
import datetime
import http.client
import json
import sys
import time


def request(addr, method, path, body=None):
    host, port = addr.rsplit(":", 1)
    conn = http.client.HTTPConnection(host, int(port), timeout=60)
    headers = {"Content-Type": "application/json"} if body is not None else {}
    conn.request(method, path, body=body, headers=headers)
    resp = conn.getresponse()
    data = resp.read()
    conn.close()
    return resp.status, data


def listing(addr, status):
    """Every job with this status (pages of 500)."""
    jobs, cursor = [], None
    while True:
        path = f"/v1/jobs?status={status}&limit=500" + (f"&cursor={cursor}" if cursor else "")
        code, data = request(addr, "GET", path)
        if code != 200:
            raise SystemExit(f"GET {path}: {code} {data[:200]!r}")
        page = json.loads(data)
        jobs += page["jobs"]
        cursor = page.get("next_cursor")
        if not cursor:
            return jobs


def when(s):
    return datetime.datetime.fromisoformat(s.replace("Z", "+00:00")).timestamp()


def main(argv):
    addr, count, spec_path, ids_out = argv[1], int(argv[2]), argv[3], argv[4]
    timeout = float(argv[argv.index("--timeout") + 1]) if "--timeout" in argv else 1800.0
    body = open(spec_path, "rb").read()
    t0 = time.monotonic()

    def submit(_):
        code, data = request(addr, "POST", "/v1/jobs", body)
        if code != 202:
            raise SystemExit(f"POST /v1/jobs: {code} {data[:300]!r}")
        return json.loads(data)["id"]

    with concurrent.futures.ThreadPoolExecutor(32) as pool:
        ids = list(pool.map(submit, range(count)))
    submitted = time.monotonic() - t0
    with open(ids_out, "w") as fh:
        fh.write("\n".join(ids) + "\n")
    wanted = set(ids)
    while True:
        done = [j for j in listing(addr, "succeeded") if j["id"] in wanted]
        if len(done) == count:
            break
        failed = [j for s in ("failed", "cancelled") for j in listing(addr, s) if j["id"] in wanted]
        if failed:
            raise SystemExit(f"{len(failed)} jobs did not succeed: {failed[0]}")
        if time.monotonic() - t0 > timeout:
            raise SystemExit(f"only {len(done)} of {count} jobs succeeded in {timeout} s")
        time.sleep(0.25)
    first = min(when(j["created_at"]) for j in done)
    last = max(when(j["finished_at"]) for j in done)
    seconds = last - first
    running = sum(when(j["finished_at"]) - when(j["started_at"]) for j in done)
    print(
        json.dumps(
            {
                "jobs": count,
                "seconds": round(seconds, 3),
                "jobs_per_second": count / seconds,
                "submit_seconds": round(submitted, 3),
                "busy_workers": round(running / seconds, 3),
                "seconds_per_job": round(running / count, 4),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv)
