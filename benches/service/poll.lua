-- wrk script: GET /v1/jobs/{id} round-robin over the ids in a file (the
-- script's first argument), each connection pausing DELAY ms (second
-- argument, default 0) between requests; prints p50/p99 and the counts as one
-- JSON line at the end.
local ids = {}
local n = 0
local pause = 0

function init(args)
  for line in io.lines(args[1]) do
    if #line > 0 then ids[#ids + 1] = line end
  end
  pause = tonumber(args[2] or "0")
  n = math.random(#ids)
end

function request()
  n = n % #ids + 1
  return wrk.format("GET", "/v1/jobs/" .. ids[n])
end

function delay()
  return pause
end

function done(summary, latency, requests)
  io.write(string.format(
    '{"requests": %d, "seconds": %.3f, "non_2xx": %d, "errors": %d, "p50_ms": %.3f, "p99_ms": %.3f, "max_ms": %.3f}\n',
    summary.requests, summary.duration / 1e6, summary.errors.status,
    summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout,
    latency:percentile(50) / 1e3, latency:percentile(99) / 1e3, latency.max / 1e3))
end
