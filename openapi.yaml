openapi: 3.1.0
info:
  title: beltrami
  version: 0.1.0
  summary: Surface-mesh adaptation by the Laplace–Beltrami target-metric method, as a service.
  description: |
    Submit a mesh in the (u, v) parameter domain of a surface x(u, v) as a job;
    workers adapt it (Hansen & Zardecki, J. Comput. Phys. 2007) and store the
    adapted mesh and a quality report. Jobs go `queued → running → succeeded |
    failed | cancelled` (and `queued → cancelled`); a running job goes back to
    `queued` when the service stops or restarts after a crash.

    Conventions that hold for every route:

    - Every error is an RFC 9457 problem, `application/problem+json`, with
      `type` = `urn:beltrami:problem:<slug>`, a fixed `title` per slug, the
      HTTP `status`, a `detail` naming the fault and, for input faults (422),
      the request `field` at fault.
    - A path that is not a route answers 404 (`not-found`, detail "no such
      route"); a route asked with a method it does not answer gives 405
      (`method-not-allowed`) with an `Allow` header (see
      `components.responses.MethodNotAllowed`). Every GET route also answers
      HEAD (the same status and headers, no body).
    - Every response carries `X-Request-Id`: the request's own when it sent
      one, otherwise a new UUID.
    - Request bodies are limited to `--max-body-bytes` (256 MiB by default),
      meshes to `--max-nodes` (2 000 000) nodes and `--max-cells` (4 000 000)
      cells, and `params.max_iterations` to `--max-iterations` (10 000). The
      numbers in this document are the defaults.
    - A store that cannot be reached gives 503 (`store-unavailable`) with
      `Retry-After: 5`; a failing store gives 500 (`internal`).
    - Authentication: every `/v1` route (and `/metrics`, unless it is served
      on its own `--metrics-addr`) needs `Authorization: Bearer <token>` when
      the service has a tokens file (`--tokens`); without a valid token it
      answers 401 (`missing-token` or `invalid-token`) with a
      `WWW-Authenticate: Bearer` challenge, before the body is read. A token
      names a tenant; every job belongs to the tenant that submitted it, and
      another tenant's job answers 404 exactly as a job that does not exist.
      Without a tokens file (on a loopback address, or with
      `--insecure-no-auth`) every request is the `anonymous` tenant's and the
      header is ignored. `/healthz` and `/readyz` are always open.
    - A `Content-Length` over `--max-body-bytes` is refused with 413 before
      any of the body is read; a body without a declared length is cut off
      with 413 once it passes the limit. A body that does not arrive within
      `--body-timeout` (120 s) gives 408 (`request-timeout`); a connection
      whose request headers (on HTTP/2: its first request) do not arrive
      within `--header-timeout` (10 s) is closed, and so is one with no
      request in flight for `--idle-timeout` (60 s) after its first.
    - Past `--max-connections` open connections, a new connection answers
      `/healthz` and `/readyz` as usual and every other route 503
      (`too-many-connections`) with `Retry-After: 1`, then closes.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearerAuth: []
tags:
  - name: jobs
    description: Adaptation jobs, their results, reports and progress.
  - name: meshes
    description: Synchronous mesh tools and the surface catalog.
  - name: operations
    description: Health, readiness and metrics.

paths:
  /v1/jobs:
    post:
      operationId: submitJob
      tags: [jobs]
      summary: Submit an adaptation job
      description: |
        Checks the surface, then the parameters, then the mesh, and queues the
        job. The body is either JSON (`application/json`: `mesh`, `surface`,
        `params`) or a multipart upload (`multipart/form-data`: a `spec` part
        with `surface`, `params` and `uv_source`, and a `mesh` file part: a
        `.glb`, a `.gltf` with embedded buffers, or a JSON mesh). The
        Content-Type's parameters are ignored and its type is compared without
        regard to case; any other type, or none, gives 415.

        The mesh must lie in the surface's domain and be consistently
        oriented (a mesh clockwise as a whole is reversed; folded cells are
        allowed and untangled).

        With an `Idempotency-Key`, a submission the tenant has made before
        under the same key (the same surface, parameters and mesh, whatever
        the transport) queues nothing and answers 202 with the job the first
        one created and `Idempotent-Replayed: true`, even when the queue is
        full; the same key with a different request gives 422
        (`idempotency-key-reused`). A key is bound to its job while the job
        is stored: deleting the job frees it. A tenant with
        `--max-queued-per-tenant` (100) jobs queued gets 429.
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: A key the client chooses per request (a UUID, say), to retry it safely.
          schema:
            type: string
            minLength: 1
            maxLength: 255
            pattern: '^[!-~]+$'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/JobRequest'
            examples:
              corkscrew-table1:
                summary: The paper's Table 1 case (api/examples/corkscrew-table1.json)
                value:
                  mesh: {generate: 'structured:101x51'}
                  surface: {kind: builtin, name: corkscrew}
                  params: {lambda2: 0.002, boundary: sliding}
              table:
                summary: The table surface with the quadratic metric (api/examples/table.json)
                value:
                  mesh: {generate: 'structured:41x41'}
                  surface: {kind: builtin, name: table}
                  params: {metric: coarse_quadratic, c: -0.001, lambda2: 0.002, boundary: sliding}
          multipart/form-data:
            schema:
              $ref: '#/components/schemas/JobUpload'
            encoding:
              spec:
                contentType: application/json
              mesh:
                contentType: model/gltf-binary, model/gltf+json, application/json
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '202':
          description: |
            Queued. `Location` is the job's URL; the body is its id, status
            and links.
          headers:
            Location:
              $ref: '#/components/headers/Location'
            Idempotent-Replayed:
              description: '`true` when the answer is the job of an earlier submission with the same `Idempotency-Key`.'
              schema:
                const: 'true'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobAccepted'
          links:
            GetJob:
              operationId: getJob
              parameters:
                id: $response.body#/id
              description: The job's status and progress.
            CancelJob:
              operationId: cancelJob
              parameters:
                id: $response.body#/id
              description: Cancel the job; it stays, as `cancelled`.
            DeleteJob:
              operationId: deleteJob
              parameters:
                id: $response.body#/id
              description: Delete the job and its data (a running job is stopped).
            GetJobResult:
              operationId: getJobResult
              parameters:
                id: $response.body#/id
              description: The adapted mesh, once the job has succeeded.
            GetJobReport:
              operationId: getJobReport
              parameters:
                id: $response.body#/id
              description: The adaptation report, once the job has succeeded.
            GetJobEvents:
              operationId: getJobEvents
              parameters:
                id: $response.body#/id
              description: The job's progress as Server-Sent Events.
        '400':
          $ref: '#/components/responses/BadRequestSubmission'
        '408':
          $ref: '#/components/responses/RequestTimeout'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaTypeSubmission'
        '422':
          $ref: '#/components/responses/UnprocessableSubmission'
        '429':
          $ref: '#/components/responses/TooManyQueued'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableSubmission'
    get:
      operationId: listJobs
      tags: [jobs]
      summary: List jobs, newest first
      description: |
        Jobs by creation, newest first, optionally of one status, a page at a
        time. Follow `links.next` (or pass `next_cursor` as `cursor`, with the
        same `status` and `limit`) for the next page; both are null on the
        last page. A query parameter other than these three gives 422.
      parameters:
        - name: status
          in: query
          required: false
          description: Only jobs in this status.
          schema:
            $ref: '#/components/schemas/JobStatus'
        - name: limit
          in: query
          required: false
          description: Jobs on one page.
          schema:
            type: integer
            minimum: 1
            maximum: 500
            default: 50
        - name: cursor
          in: query
          required: false
          description: Continue after this cursor (a `next_cursor` of an earlier page; opaque).
          schema:
            type: string
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: One page of jobs.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobList'
        '422':
          $ref: '#/components/responses/UnprocessableQuery'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJob
      tags: [jobs]
      summary: A job's status and progress
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The job.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'
    delete:
      operationId: deleteJob
      tags: [jobs]
      summary: Delete a job and its data
      description: |
        The job is gone with its input, result and report, whatever its
        status: a queued job never runs, a running job is cancelled (its
        solve stops within one iteration and writes nothing). To cancel a job
        and keep it, use `POST /v1/jobs/{id}/cancel`.
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '204':
          description: The job is deleted.
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}/cancel:
    parameters:
      - $ref: '#/components/parameters/JobId'
    post:
      operationId: cancelJob
      tags: [jobs]
      summary: Cancel a job and keep it
      description: |
        - A queued job is cancelled at once: 200 with the job, now `cancelled`.
        - A running job is asked to stop: 202 with the job, still `running`,
          `cancel_requested: true`; its worker stops within one iteration and
          the job becomes `cancelled`.
        - A finished job cannot be cancelled: 409 (`already-finished`).
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The job was queued and is now cancelled.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '202':
          description: The job is running; its cancellation was requested.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '409':
          description: The job has already finished (`already-finished`).
          content:
            application/problem+json:
              schema:
                allOf:
                  - $ref: '#/components/schemas/Problem'
                  - properties:
                      type:
                        enum:
                          - urn:beltrami:problem:already-finished
                      title:
                        enum: [Conflict]
                      status:
                        const: 409
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}/result:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJobResult
      tags: [jobs]
      summary: The adapted mesh of a succeeded job
      description: |
        The format is `?format=` when given (and `Accept` is then not
        looked at), otherwise the `Accept` header's acceptable type with the
        highest q-value (the first of equal ones): `application/json`,
        `application/*` and `*/*` give the JSON mesh, `model/gltf-binary` a
        `.glb`, `model/gltf+json` and `model/*` a `.gltf`; types with
        `q=0` and other types are passed over. No `Accept` header gives JSON;
        an `Accept` header with none of these types gives 406. The format
        (422, 406) is checked before the job (404, 409).

        The JSON mesh carries `xyz` = x(u, v) of every node. The glTF forms
        carry one vertex per node (POSITION = x(u, v), NORMAL, TEXCOORD_0 =
        (u, v)), a colour per node from the quality of the cells around it,
        and the cells in the mesh's `extras.beltrami.cells`, so that they can
        be uploaded again as they are.
      parameters:
        - name: format
          in: query
          required: false
          description: The result format; overrides `Accept`.
          schema:
            type: string
            enum: [json, glb, gltf]
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The adapted mesh.
          headers:
            Vary:
              description: Always `accept`.
              schema:
                type: string
                const: accept
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MeshResult'
            model/gltf-binary:
              schema:
                type: string
                format: binary
            model/gltf+json:
              schema:
                $ref: '#/components/schemas/Gltf'
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '406':
          $ref: '#/components/responses/NotAcceptable'
        '409':
          $ref: '#/components/responses/Conflict'
        '422':
          $ref: '#/components/responses/UnprocessableQuery'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}/report:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJobReport
      tags: [jobs]
      summary: The adaptation report of a succeeded job
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The report (`api/schemas/report.schema.json`).
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Report'
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '409':
          $ref: '#/components/responses/Conflict'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}/events:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJobEvents
      tags: [jobs]
      summary: A job's progress as Server-Sent Events
      description: |
        The job is looked at every 200 ms. Events:

        - `update`: the job (a `Job`, as `GET /v1/jobs/{id}` shows it, as one
          line of JSON), sent first and then whenever its status or its
          progress iteration changes (so not every iteration is seen);
        - `end`: the finished job (a `Job`), once it is `succeeded`, `failed`
          or `cancelled`; or `{}` when the job was deleted meanwhile. The
          stream then closes.

        A job that has already finished gives a single `end` event. Comment
        lines (`:`) keep the connection alive every 15 s. The stream also
        closes, without an `end` event, when the server shuts down. Events
        have no `id:` and there is no resumption (`Last-Event-ID`).

        ```
        event: update
        data: {"id":"…","status":"running","progress":{"iteration":12,…},…}

        event: end
        data: {"id":"…","status":"succeeded",…}
        ```
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: An event stream; each event's data is a `Job` (or `{}` for a deleted job's `end`).
          headers:
            Cache-Control:
              description: Always `no-cache`.
              schema:
                type: string
                const: no-cache
          content:
            text/event-stream:
              schema:
                description: |
                  One Server-Sent Event: `event: update` with the job (as
                  `GET /v1/jobs/{id}` shows it) as JSON in `data` whenever its
                  status or progress changes; `event: end` with the finished
                  job (or `{}` if it was deleted meanwhile), after which the
                  stream closes. Comment lines keep the connection alive.
                type: object
                required: [event, data]
                properties:
                  event:
                    type: string
                    enum: [update, end]
                  data:
                    type: string
                    contentMediaType: application/json
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

  /v1/jobs/{id}/preview.png:
    parameters:
      - $ref: '#/components/parameters/JobId'
    get:
      operationId: getJobPreview
      tags: [jobs]
      summary: A PNG picture of a job's adapted or initial mesh
      description: |
        The adapted mesh of a succeeded job (`mesh=adapted`, the default) or
        the input mesh of any stored job (`mesh=initial`), drawn in the
        parameter domain (`view=parameter`: the cells in (u, v) with their
        edges) or on the surface (`view=surface`: an orthographic 3-D view,
        hidden cells removed by depth order). Cells are coloured by their
        mean deviation from orthogonality (`color=quality`, blue 0° to red
        45° and more) or by Gaussian curvature (`color=curvature`, blue to
        red, symmetric about 0), with a colour bar; a caption gives the
        mesh's mean and standard deviation and its folded cells.

        The query (422) is checked before the job (404, 409). A few previews
        render at once (one per core), within a budget of pixels across them
        (two of 4096x4096); past it the answer is 503 (`previews-busy`) with
        `Retry-After`.
      parameters:
        - name: view
          in: query
          required: false
          description: Where the mesh is drawn.
          schema:
            type: string
            enum: [parameter, surface]
            default: surface
        - name: color
          in: query
          required: false
          description: What the cell colours show.
          schema:
            type: string
            enum: [quality, curvature]
            default: quality
        - name: size
          in: query
          required: false
          description: The picture's width and height in pixels, `WIDTHxHEIGHT`, each 64 to 4096.
          schema:
            type: string
            pattern: '^[0-9]+[xX][0-9]+$'
            default: 800x600
        - name: mesh
          in: query
          required: false
          description: The adapted mesh (only for a succeeded job) or the job's input mesh.
          schema:
            type: string
            enum: [adapted, initial]
            default: adapted
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The picture.
          content:
            image/png:
              schema:
                type: string
                format: binary
        '400':
          $ref: '#/components/responses/BadRequestPath'
        '404':
          $ref: '#/components/responses/NotFound'
        '409':
          $ref: '#/components/responses/Conflict'
        '422':
          $ref: '#/components/responses/UnprocessableQuery'
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailablePreview'

  /v1/quality:
    post:
      operationId: assessQuality
      tags: [meshes]
      summary: The quality report of a mesh on a surface, at once
      description: |
        The same mesh and surface forms as a job submission (a JSON mesh or a
        generator spec), without `params`. Only `application/json` (compared
        with regard to case: `Application/JSON` gives 415 here, unlike on
        `POST /v1/jobs`).
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/QualityRequest'
            examples:
              quality:
                summary: A small hybrid mesh on the table surface (api/examples/quality.json)
                value:
                  mesh:
                    uv: [[0, 0], [0.5, 0], [1, 0], [0, 0.5], [0.5, 0.5], [1, 0.5], [0, 1], [0.5, 1], [1, 1]]
                    cells: [[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8], [4, 8, 7]]
                  surface: {kind: builtin, name: table}
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The quality report.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/QualityReport'
        '400':
          $ref: '#/components/responses/BadRequestJson'
        '408':
          $ref: '#/components/responses/RequestTimeout'
        '413':
          $ref: '#/components/responses/PayloadTooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaTypeQuality'
        '422':
          $ref: '#/components/responses/UnprocessableQuality'
        '500':
          $ref: '#/components/responses/InternalError'

  /v1/surfaces:
    get:
      operationId: listSurfaces
      tags: [meshes]
      summary: The built-in surfaces
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The catalog.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SurfaceCatalog'

  /healthz:
    get:
      operationId: healthz
      tags: [operations]
      security: []
      summary: The process answers
      responses:
        '200':
          description: Always, while the process runs.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                additionalProperties: false
                properties:
                  status:
                    const: ok

  /readyz:
    get:
      operationId: readyz
      tags: [operations]
      security: []
      summary: The job store answers
      responses:
        '200':
          description: Ready.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                additionalProperties: false
                properties:
                  status:
                    const: ready
        '503':
          $ref: '#/components/responses/NotReady'

  /metrics:
    get:
      operationId: metrics
      tags: [operations]
      summary: Prometheus / OpenMetrics exposition
      description: |
        `Content-Type: application/openmetrics-text; version=1.0.0;
        charset=utf-8`, whatever the `Accept` header. Metrics (prefix
        `beltrami_`): `jobs{status}` (gauge, read from the store on each
        scrape), `queue_depth` (gauge), `job_duration_seconds{status}`
        (histogram of the time a worker spent on a job, by outcome:
        `succeeded`, `failed`, `timeout`, `cancelled`, `requeued`, `superseded`,
        `store_error`), `http_request_duration_seconds{method,route,status}`
        (histogram) and `http_requests_total{method,route,status}` (counter),
        `route` being the route template or `unmatched`. Ends with `# EOF`.
        With a tokens file it needs a token (any tenant's) on the API's
        address; with `--metrics-addr` it is served, open, on that address
        only, and the API's address answers 404 here.
      responses:
        '401':
          $ref: '#/components/responses/Unauthorized'
        '200':
          description: The exposition text.
          content:
            application/openmetrics-text:
              schema:
                type: string
        '500':
          $ref: '#/components/responses/InternalError'
        '503':
          $ref: '#/components/responses/ServiceUnavailableStore'

components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      description: |
        A token from the service's tokens file (`--tokens FILE`: one
        `tenant:sha256-hex-of-token` a line). The token names the tenant the
        request acts for.
  parameters:
    JobId:
      name: id
      in: path
      required: true
      description: The job's id, as `POST /v1/jobs` returned it.
      schema:
        type: string

  headers:
    Location:
      description: The job's URL, `/v1/jobs/{id}` (relative).
      required: true
      schema:
        type: string
        pattern: '^/v1/jobs/[^/]+$'
    RetryAfter:
      description: Seconds to wait before trying again (5).
      required: true
      schema:
        type: integer
        minimum: 0
    Allow:
      description: The methods the route answers, comma-separated (`GET,HEAD,POST`).
      required: true
      schema:
        type: string
    XRequestId:
      description: The request's `X-Request-Id`, or a new UUID. On every response.
      schema:
        type: string

  responses:
    Unauthorized:
      description: No bearer token (`missing-token`), or one that is not valid (`invalid-token`).
      headers:
        WWW-Authenticate:
          description: '`Bearer realm="beltrami"`, with `error="invalid_token"` or `error="invalid_request"` when a token was given.'
          schema:
            type: string
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:missing-token
                      - urn:beltrami:problem:invalid-token
                  title:
                    const: Unauthorized
                  status:
                    const: 401
                not:
                  required: [field]
    RequestTimeout:
      description: The body did not arrive within `--body-timeout`.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:request-timeout
                  title:
                    const: Request timeout
                  status:
                    const: 408
                not:
                  required: [field]
    TooManyQueued:
      description: The tenant has `--max-queued-per-tenant` jobs queued already.
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:tenant-queue-full
                  title:
                    const: Too many queued jobs
                  status:
                    const: 429
                not:
                  required: [field]
    BadRequestSubmission:
      description: Malformed JSON (`invalid-json`), an unreadable body (`invalid-body`) or a malformed multipart body or a part without a name (`invalid-multipart`).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:invalid-json
                      - urn:beltrami:problem:invalid-body
                      - urn:beltrami:problem:invalid-multipart
                  title:
                    enum: [Malformed JSON, Bad request]
                  status:
                    const: 400
                not:
                  required: [field]
    BadRequestPath:
      description: A job id that is not valid text after percent-decoding (`invalid-path`).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:invalid-path
                  title:
                    enum: [Bad request]
                  status:
                    const: 400
    BadRequestJson:
      description: Malformed JSON (`invalid-json`) or an unreadable body (`invalid-body`).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:invalid-json
                      - urn:beltrami:problem:invalid-body
                  title:
                    enum: [Malformed JSON, Bad request]
                  status:
                    const: 400
                not:
                  required: [field]
    NotFound:
      description: There is no such job.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:not-found
                  title:
                    const: Not found
                  status:
                    const: 404
                not:
                  required: [field]
    MethodNotAllowed:
      description: |
        The route does not answer this method (any method other than those
        listed for the path). Sent by the router for every path of this
        document, so it is declared here once rather than on an operation.
      headers:
        Allow:
          $ref: '#/components/headers/Allow'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:method-not-allowed
                  title:
                    const: Method not allowed
                  status:
                    const: 405
                not:
                  required: [field]
    NotAcceptable:
      description: No `?format=` and the `Accept` header names none of the result's types.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:not-acceptable
                  title:
                    const: Not acceptable
                  status:
                    const: 406
                not:
                  required: [field]
    Conflict:
      description: |
        The job has no result, report or adapted-mesh preview: it is still
        `queued` or `running` (`not-finished`), or it `failed` or was
        `cancelled` (`no-result`).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:not-finished
                      - urn:beltrami:problem:no-result
                  title:
                    const: Conflict
                  status:
                    const: 409
                not:
                  required: [field]
    PayloadTooLarge:
      description: The body (or a multipart part) is over `--max-body-bytes`.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:too-large
                  title:
                    const: Request too large
                  status:
                    const: 413
                not:
                  required: [field]
    UnsupportedMediaTypeSubmission:
      description: The Content-Type is missing or neither `application/json` nor `multipart/form-data`.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/ProblemUnsupportedMediaType'
    UnsupportedMediaTypeQuality:
      description: The Content-Type is missing or not `application/json`.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/ProblemUnsupportedMediaType'
    UnprocessableSubmission:
      description: |
        Well-formed but invalid input; `field` names it. `invalid-request`
        (`body`: an unknown top-level field or a body that is not an object;
        `spec`: no `spec` part; `spec.mesh`: a mesh inside `spec`; the name of
        an unknown multipart part), `invalid-surface` (`surface`: missing,
        malformed, an unknown built-in, an expression that does not parse, a
        bad domain, a NURBS field at fault, a surface that is not finite or
        singular),
        `invalid-params` (`params` or `params.<name>`), `invalid-uv_source`
        (`uv_source`), `invalid-mesh` (`mesh`, `mesh.generate`),
        `limit-exceeded` (`mesh`: too many nodes or cells;
        `params.max_iterations`: over `--max-iterations`),
        `invalid-idempotency-key` and `idempotency-key-reused`
        (`Idempotency-Key`: not 1 to 255 visible ASCII characters; used
        before by this tenant with a different request).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - required: [field]
                properties:
                  type:
                    enum:
                      - urn:beltrami:problem:invalid-request
                      - urn:beltrami:problem:invalid-surface
                      - urn:beltrami:problem:invalid-params
                      - urn:beltrami:problem:invalid-uv_source
                      - urn:beltrami:problem:invalid-mesh
                      - urn:beltrami:problem:limit-exceeded
                      - urn:beltrami:problem:invalid-idempotency-key
                      - urn:beltrami:problem:idempotency-key-reused
                  title:
                    const: Invalid input
                  status:
                    const: 422
    UnprocessableQuality:
      description: |
        Well-formed but invalid input; `field` names it. `invalid-request`
        (`body`, or `params`: a quality request takes none),
        `invalid-surface` (`surface`), `invalid-mesh` (`mesh`,
        `mesh.generate`), `limit-exceeded` (`mesh`).
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - required: [field]
                properties:
                  type:
                    enum:
                      - urn:beltrami:problem:invalid-request
                      - urn:beltrami:problem:invalid-surface
                      - urn:beltrami:problem:invalid-mesh
                      - urn:beltrami:problem:limit-exceeded
                  title:
                    const: Invalid input
                  status:
                    const: 422
    UnprocessableQuery:
      description: |
        A bad query string (`invalid-query`): `field` is `status`, `limit`,
        `format`, `view`, `color`, `size` or `mesh` for a bad value, `query`
        for an unknown parameter or a value of the wrong type.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - required: [field]
                properties:
                  type:
                    const: urn:beltrami:problem:invalid-query
                  title:
                    const: Invalid input
                  status:
                    const: 422
                  field:
                    enum: [query, status, limit, format, view, color, size, mesh]
    InternalError:
      description: The store failed, a stored job could not be read back or converted, or a task stopped unexpectedly.
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:internal
                  title:
                    const: Internal error
                  status:
                    const: 500
                not:
                  required: [field]
    ServiceUnavailableStore:
      description: The job store cannot be reached.
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:store-unavailable
                  title:
                    const: Store unavailable
                  status:
                    const: 503
                not:
                  required: [field]
    ServiceUnavailableSubmission:
      description: '`--queue-capacity` jobs are already queued (`queue-full`), or the job store cannot be reached (`store-unavailable`).'
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:queue-full
                      - urn:beltrami:problem:store-unavailable
                  title:
                    enum: [Queue full, Store unavailable]
                  status:
                    const: 503
                not:
                  required: [field]
    ServiceUnavailablePreview:
      description: As many previews are rendering as the service renders at once, or their pixels fill its budget (`previews-busy`), or the job store cannot be reached (`store-unavailable`).
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    enum:
                      - urn:beltrami:problem:previews-busy
                      - urn:beltrami:problem:store-unavailable
                  title:
                    enum: [Previews busy, Store unavailable]
                  status:
                    const: 503
                not:
                  required: [field]
    NotReady:
      description: The job store does not answer.
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            allOf:
              - $ref: '#/components/schemas/Problem'
              - properties:
                  type:
                    const: urn:beltrami:problem:not-ready
                  title:
                    const: Not ready
                  status:
                    const: 503
                not:
                  required: [field]

  schemas:
    Problem:
      description: An RFC 9457 problem.
      type: object
      required: [type, title, status, detail]
      additionalProperties: false
      properties:
        type:
          description: '`urn:beltrami:problem:<slug>`, stable.'
          type: string
          pattern: '^urn:beltrami:problem:[a-z_-]+$'
        title:
          description: Fixed for each slug.
          type: string
        status:
          description: The HTTP status.
          type: integer
          minimum: 400
          maximum: 599
        detail:
          description: What is wrong, naming the value at fault.
          type: string
        field:
          description: 'The request field at fault (`surface`, `params.lambda2`, `mesh`, `mesh.generate`, `query`, …); on 422 only.'
          type: string

    ProblemUnsupportedMediaType:
      allOf:
        - $ref: '#/components/schemas/Problem'
        - properties:
            type:
              const: urn:beltrami:problem:unsupported-media-type
            title:
              const: Unsupported media type
            status:
              const: 415
          not:
            required: [field]

    JobStatus:
      type: string
      enum: [queued, running, succeeded, failed, cancelled]

    JobRequest:
      description: A job submitted as JSON.
      type: object
      required: [mesh, surface]
      additionalProperties: false
      properties:
        mesh:
          $ref: '#/components/schemas/MeshInput'
        surface:
          $ref: '#/components/schemas/SurfaceSpec'
        params:
          description: Solver parameters; absent or null means every default.
          anyOf:
            - $ref: '#/components/schemas/Params'
            - type: 'null'
        uv_source:
          description: Accepted and ignored in a JSON body (any value); it matters for multipart glTF uploads only.

    JobUpload:
      description: A job submitted as `multipart/form-data`. No other part is accepted.
      type: object
      required: [spec, mesh]
      additionalProperties: false
      properties:
        spec:
          $ref: '#/components/schemas/UploadSpec'
        mesh:
          description: |
            The mesh file: `.glb`, `.gltf` with embedded (`data:`) buffers, or
            a JSON mesh. Recognised by the part's Content-Type
            (`model/gltf-binary`, `model/gltf+json`), then by a body starting
            with `glTF` (glb), then by the file name (`.glb`, `.gltf`), then
            by a JSON object with an `asset` member (gltf); anything else is
            read as a JSON mesh (so `application/json` needs no special
            handling). glTF meshes take every TRIANGLES primitive; vertices
            are welded and (u, v) found as `uv_source` says; a file written by
            this service brings its cells (quadrilaterals too) back from
            `extras`.
          type: string
          format: binary

    UploadSpec:
      description: The `spec` part of a multipart upload (JSON; its own Content-Type is not looked at).
      type: object
      required: [surface]
      additionalProperties: false
      properties:
        surface:
          $ref: '#/components/schemas/SurfaceSpec'
        params:
          description: Solver parameters; absent or null means every default.
          anyOf:
            - $ref: '#/components/schemas/Params'
            - type: 'null'
        uv_source:
          description: |
            Where the (u, v) of glTF vertices come from: `texcoord` (the
            default): TEXCOORD_0; `position_xy`: u = x, v = y of POSITION (for
            graphs z = f(u, v)); `project`: x(u, v) is inverted for every
            POSITION (within 1e-6 of the surface). Not used for a JSON mesh.
            Null means the default.
          anyOf:
            - type: string
              enum: [texcoord, position_xy, project]
              default: texcoord
            - type: 'null'

    QualityRequest:
      description: A mesh and a surface to measure.
      type: object
      required: [mesh, surface]
      additionalProperties: false
      properties:
        mesh:
          $ref: '#/components/schemas/MeshInput'
        surface:
          $ref: '#/components/schemas/SurfaceSpec'
        params:
          description: Not taken; any value other than null gives 422.
          type: 'null'
        uv_source:
          description: Accepted and ignored (any value).

    MeshInput:
      description: The input mesh, inline or generated over the surface's domain.
      oneOf:
        - $ref: '#/components/schemas/Mesh'
        - $ref: '#/components/schemas/MeshGenerate'

    MeshGenerate:
      description: |
        A generated mesh: `structured:NUxNV` (a uniform grid of NU × NV nodes,
        NU, NV ≥ 2, quadrilaterals), `triangles:NUxNV` (the same grid, each
        square split along its (i+1, j)–(i, j+1) diagonal) or
        `delaunay:N[:SEED]` (N ≥ 4 nodes: the domain edges evenly, the
        interior at random from SEED (0 when left out), Delaunay-triangulated
        in (u, v)). The node count must be within `--max-nodes`.
      type: object
      required: [generate]
      additionalProperties: false
      properties:
        generate:
          type: string
          pattern: '^(?:(?:structured|triangles):\+?[0-9]+x\+?[0-9]+|delaunay:\+?[0-9]+(?::\+?[0-9]+)?)$'
          examples: ['structured:101x51', 'triangles:101x51', 'delaunay:4000', 'delaunay:4000:7']

    Mesh:
      description: |
        The JSON mesh format: a copy of `api/schemas/mesh.schema.json` (its
        `prefixItems` written as `items` with `minItems`/`maxItems`, the same
        constraint). A hybrid triangle/quadrilateral mesh in the (u, v)
        parameter domain of a surface. Other fields are allowed and ignored.
        A request's mesh must also have at least one node and one cell, lie
        in the surface's domain, use each node once per cell, share each edge
        between at most two cells and be consistently oriented.
      type: object
      required: [uv, cells]
      properties:
        uv:
          description: 'The nodes: one [u, v] pair per node. Node k is entry k (0-based).'
          type: array
          items:
            type: array
            items:
              type: number
            minItems: 2
            maxItems: 2
        cells:
          description: 'Triangles [i, j, k] and bilinear quadrilaterals [i, j, k, l] of 0-based node indices, counter-clockwise in (u, v). A mesh clockwise as a whole is reoriented on input.'
          type: array
          items:
            type: array
            items:
              type: integer
              minimum: 0
            minItems: 3
            maxItems: 4
        xyz:
          description: 'Ignored on input (positions always come from x(u, v)); when present it must have as many entries as uv. On output: x(u, v) of each node (null for a coordinate that is not finite).'
          type: [array, 'null']
          items:
            type: array
            items:
              type: [number, 'null']
            minItems: 3
            maxItems: 3

    MeshResult:
      description: An adapted mesh in the JSON mesh format; `xyz` is always there.
      allOf:
        - $ref: '#/components/schemas/Mesh'
        - required: [xyz]
          properties:
            xyz:
              type: array

    Gltf:
      description: A glTF 2.0 document (`.gltf`) with its buffer embedded as a `data:` URI.
      type: object
      required: [asset]
      properties:
        asset:
          type: object
          required: [version]
          properties:
            version:
              const: '2.0'

    SurfaceSpec:
      description: |
        Which surface: a built-in one by name, a graph z = f(u, v), a
        parametric map x(u, v) = (x, y, z), or a NURBS / B-spline patch.
        `domain` is `[u0, u1, v0, v1]` with finite u0 < u1 and v0 < v1.
        Expressions use numbers, `u v` (and `x y` as their aliases), `pi e`,
        `+ - * / ^`, parentheses and `sin cos tan asin acos atan atan2 sinh
        cosh tanh exp ln log sqrt abs pow min max`, at most 4096 characters
        and 64 levels of nesting. A surface that is not finite or singular on
        a sample grid of its domain, or one that does not close where it is
        said to be periodic, is rejected. Unknown fields are rejected.
      oneOf:
        - $ref: '#/components/schemas/SurfaceBuiltin'
        - $ref: '#/components/schemas/SurfaceExplicit'
        - $ref: '#/components/schemas/SurfaceParametric'
        - $ref: '#/components/schemas/SurfaceNurbs'
      discriminator:
        propertyName: kind
        mapping:
          builtin: '#/components/schemas/SurfaceBuiltin'
          explicit: '#/components/schemas/SurfaceExplicit'
          parametric: '#/components/schemas/SurfaceParametric'
          nurbs: '#/components/schemas/SurfaceNurbs'

    SurfaceBuiltin:
      type: object
      required: [kind, name]
      additionalProperties: false
      properties:
        kind:
          const: builtin
        name:
          description: A name from `GET /v1/surfaces` (`-` may stand for `_`).
          type: string
          enum: [plane, monkey_saddle, monkey-saddle, table, corrugated, corkscrew, sphere, torus, cylinder]

    SurfaceExplicit:
      type: object
      required: [kind, f, domain]
      additionalProperties: false
      properties:
        kind:
          const: explicit
        f:
          description: The height z = f(u, v).
          type: string
          minLength: 1
          maxLength: 4096
        domain:
          $ref: '#/components/schemas/Domain'

    SurfaceParametric:
      type: object
      required: [kind, x, y, z, domain]
      additionalProperties: false
      properties:
        kind:
          const: parametric
        x:
          type: string
          minLength: 1
          maxLength: 4096
        y:
          type: string
          minLength: 1
          maxLength: 4096
        z:
          type: string
          minLength: 1
          maxLength: 4096
        domain:
          $ref: '#/components/schemas/Domain'
        periodic_u:
          description: The surface closes on itself in u (x(u0, v) = x(u1, v)); sliding then keeps the seam closed.
          type: boolean
          default: false
        periodic_v:
          type: boolean
          default: false

    SurfaceNurbs:
      description: |
        A NURBS patch (a B-spline one without `weights`) of degree p × q over
        its knot box `[knots_u[p], knots_u[n_u]] × [knots_v[q], knots_v[n_v]]`:
        n_u rows of n_v control points, at most 65536 in all, with
        n_u + p + 1 and n_v + q + 1 non-decreasing knots. Interior knots may
        repeat up to the degree: at a knot repeated m times the patch is
        C^(p−m), with a crease where m = p; its second derivatives, and so the
        Beltrami differentials, jump across a knot line where m ≥ p − 1,
        finite on either side. A patch
        with h = det h_ij = 0 at a sample point (several in each knot span),
        or one that does not close where it is said to be periodic, is
        rejected; every fault names its field and index (`knots_u[4]`,
        `weights[2][0]`).
      type: object
      required: [kind, degree, knots_u, knots_v, control_points]
      additionalProperties: false
      properties:
        kind:
          const: nurbs
        degree:
          description: '[p, q], the degrees in u and in v.'
          type: array
          items:
            type: integer
            minimum: 1
            maximum: 10
          minItems: 2
          maxItems: 2
        knots_u:
          description: n_u + p + 1 non-decreasing knots.
          type: array
          items:
            type: number
          minItems: 4
        knots_v:
          description: n_v + q + 1 non-decreasing knots.
          type: array
          items:
            type: number
          minItems: 4
        control_points:
          description: n_u rows of n_v points [x, y, z] (every row as long); at least degree + 1 each way.
          type: array
          minItems: 2
          items:
            type: array
            minItems: 2
            items:
              type: array
              items:
                type: number
              minItems: 3
              maxItems: 3
        weights:
          description: One positive weight a control point, in the same rows; without them the patch is a (non-rational) B-spline.
          type: array
          minItems: 2
          items:
            type: array
            minItems: 2
            items:
              type: number
              exclusiveMinimum: 0
        periodic_u:
          description: The patch closes on itself in u (x(u0, v) = x(u1, v), checked to 1e-9 of the control net's size); sliding then keeps the seam closed.
          type: boolean
          default: false
        periodic_v:
          type: boolean
          default: false

    Domain:
      description: The parameter rectangle [u0, u1, v0, v1], u0 < u1, v0 < v1.
      type: array
      items:
        type: number
      minItems: 4
      maxItems: 4

    Params:
      description: |
        Solver parameters; every field has a default and unknown fields are
        rejected. In a job, its report and its listing, every field is
        filled in.
      type: object
      additionalProperties: false
      properties:
        lambda2:
          description: Dilatation parameter λ² (Eq. 32), the weight of the surface's Beltrami differentials; 0 smooths in (u, v) only.
          type: number
          minimum: 0
          default: 0.002
        metric:
          description: 'Target metric: the element''s own shape (`euclidean`) or coarse-grained vertices (`coarse`), optionally plus c ∇f∇fᵀ (`*_quadratic`).'
          type: string
          enum: [euclidean, euclidean_quadratic, coarse, coarse_quadratic]
          default: coarse
        c:
          description: Weight of the quadratic target-metric term (the paper uses −0.001 on the table surface).
          type: number
          default: -0.001
        boundary:
          description: '`sliding`: boundary nodes move along their domain edge, corners stay, periodic seams stay closed; `fixed`: boundary nodes stay.'
          type: string
          enum: [fixed, sliding]
          default: sliding
        max_iterations:
          description: Upper bound on Picard iterations (at most `--max-iterations`, 10 000 by default).
          type: integer
          minimum: 1
          maximum: 10000
          default: 1000
        tolerance:
          description: Displacement tolerance in (u, v) units.
          type: number
          minimum: 0
          default: 1.0e-9
        stop:
          description: '`best`: keep the best iterate by the quality metric, stop after `patience` iterations without improvement (or at `tolerance`, or `max_iterations`); `tolerance`: stop when the largest displacement ≤ `tolerance`; `iterations`: run exactly `max_iterations`.'
          type: string
          enum: [best, tolerance, iterations]
          default: best
        patience:
          description: '`best`: iterations without improvement before stopping.'
          type: integer
          minimum: 1
          maximum: 18446744073709551615
          default: 50
        quadrature:
          description: Gauss rule for quadrilaterals, 2 × 2 or 3 × 3.
          type: string
          enum: [gauss2, gauss3]
          default: gauss2

    ParamsFilled:
      description: Solver parameters with every field filled in, as jobs and reports show them.
      type: object
      required: [lambda2, metric, c, boundary, max_iterations, tolerance, stop, patience, quadrature]
      additionalProperties: false
      properties:
        lambda2:
          type: number
          minimum: 0
        metric:
          type: string
          enum: [euclidean, euclidean_quadratic, coarse, coarse_quadratic]
        c:
          type: number
        boundary:
          type: string
          enum: [fixed, sliding]
        max_iterations:
          type: integer
          minimum: 1
        tolerance:
          type: number
          minimum: 0
        stop:
          type: string
          enum: [best, tolerance, iterations]
        patience:
          type: integer
          minimum: 1
        quadrature:
          type: string
          enum: [gauss2, gauss3]

    Links:
      type: object
      required: [self, result, report, events, cancel, preview]
      additionalProperties: false
      properties:
        self:
          type: string
          pattern: '^/v1/jobs/[^/]+$'
        cancel:
          type: string
          pattern: '^/v1/jobs/[^/]+/cancel$'
        result:
          type: string
          pattern: '^/v1/jobs/[^/]+/result$'
        report:
          type: string
          pattern: '^/v1/jobs/[^/]+/report$'
        events:
          type: string
          pattern: '^/v1/jobs/[^/]+/events$'
        preview:
          type: string
          pattern: '^/v1/jobs/[^/]+/preview\.png$'

    JobAccepted:
      description: A job just queued, or, answering a repeated submission (`Idempotent-Replayed`), the job the first one created.
      type: object
      required: [id, status, links]
      additionalProperties: false
      properties:
        id:
          type: string
        status:
          description: '`queued` for a new job; the job''s status now for a replay.'
          $ref: '#/components/schemas/JobStatus'
        links:
          $ref: '#/components/schemas/Links'

    Job:
      description: A job as the API shows it (`JobView`).
      type: object
      required: [id, status, created_at, attempts, cancel_requested, surface, params, mesh, links]
      additionalProperties: false
      properties:
        id:
          type: string
        status:
          $ref: '#/components/schemas/JobStatus'
        created_at:
          description: RFC 3339, UTC, milliseconds (`2026-01-02T03:04:05.678Z`).
          type: string
          format: date-time
        started_at:
          description: When a worker last claimed the job; absent while it is queued.
          type: string
          format: date-time
        finished_at:
          description: When it succeeded, failed or was cancelled; absent before.
          type: string
          format: date-time
        progress:
          $ref: '#/components/schemas/IterationInfo'
        error:
          $ref: '#/components/schemas/JobError'
        attempts:
          description: How many times a worker has claimed the job.
          type: integer
          minimum: 0
          maximum: 4294967295
        cancel_requested:
          description: A cancellation was asked for while the job was running.
          type: boolean
        surface:
          $ref: '#/components/schemas/SurfaceSpec'
        params:
          $ref: '#/components/schemas/ParamsFilled'
        mesh:
          $ref: '#/components/schemas/MeshInfo'
        links:
          $ref: '#/components/schemas/Links'

    JobError:
      description: Why a job failed.
      type: object
      required: [kind, message]
      additionalProperties: false
      properties:
        kind:
          description: '`invalid_input` (the mesh or surface could not be used), `solver` (the solve broke down), `timeout` (the attempt ran longer than `--job-timeout`, 3600 s), `lease_expired` (its worker stopped renewing its lease on each of its attempts), `internal`.'
          type: string
          enum: [invalid_input, solver, timeout, lease_expired, internal]
        message:
          type: string

    MeshInfo:
      description: The input mesh's size and where it came from.
      type: object
      required: [nodes, cells, source]
      additionalProperties: false
      properties:
        nodes:
          type: integer
          minimum: 1
        cells:
          type: integer
          minimum: 1
        source:
          description: '`json`, `glb`, `gltf`, or the generator spec in its canonical form (`structured:101x51`; `delaunay:4000` for seed 0).'
          type: string
          pattern: '^(?:json|glb|gltf|(?:structured|triangles):[0-9]+x[0-9]+|delaunay:[0-9]+(?::[1-9][0-9]*)?)$'

    JobList:
      description: One page of jobs, newest first.
      type: object
      required: [jobs, next_cursor, links]
      additionalProperties: false
      properties:
        jobs:
          type: array
          items:
            $ref: '#/components/schemas/Job'
        next_cursor:
          description: The cursor of the next page; null on the last page.
          type: [string, 'null']
        links:
          type: object
          required: [next]
          additionalProperties: false
          properties:
            next:
              description: '`/v1/jobs?limit=…&cursor=…[&status=…]`; null on the last page.'
              type: [string, 'null']

    Real:
      description: A number; null stands for a value that is not finite (JSON has no NaN or Infinity), such as the aspect ratio of a cell with a zero-length edge.
      type: [number, 'null']

    IterationInfo:
      description: The last iteration's progress.
      type: object
      required: [iteration, max_iterations, displacement, mean_deviation_deg, folded_cells, best_iteration, best_mean_deviation_deg]
      additionalProperties: false
      properties:
        iteration:
          type: integer
          minimum: 1
        max_iterations:
          type: integer
          minimum: 1
        displacement:
          description: Largest nodal displacement in (u, v) in this iteration.
          type: number
          minimum: 0
        mean_deviation_deg:
          description: Mean deviation from orthogonality of this iterate, degrees.
          $ref: '#/components/schemas/Real'
        folded_cells:
          type: integer
          minimum: 0
        best_iteration:
          description: The best iterate so far (by folded cells, then mean deviation); 0 is the input.
          type: integer
          minimum: 0
        best_mean_deviation_deg:
          $ref: '#/components/schemas/Real'

    IterationRecord:
      description: One row of a report's history.
      type: object
      required: [iteration, displacement, mean_deviation_deg, folded_cells, step]
      additionalProperties: false
      properties:
        iteration:
          type: integer
          minimum: 1
        displacement:
          type: number
          minimum: 0
        mean_deviation_deg:
          $ref: '#/components/schemas/Real'
        folded_cells:
          type: integer
          minimum: 0
        step:
          description: Step length after damping (1 when the full step was taken).
          type: number
          exclusiveMinimum: 0
          maximum: 1

    QualitySummary:
      description: |
        A mesh's quality on the surface. The paper's metric: for every corner
        of every cell, the angle between the straight 3-D edges meeting
        there, deviating by |θ − 90°| (quads) or |θ − 60°| (triangles); mean
        and population standard deviation over all corners. Also the corner
        angles' range, aspect ratio (longest over shortest edge of a cell),
        scaled Jacobian (1 for an ideal cell, ≤ 0 for a folded one) and the
        folded cells in (u, v).
      type: object
      required: [mean_deviation_deg, std_deviation_deg, max_deviation_deg, min_angle_deg, max_angle_deg, folded_cells, degenerate_corners, corners, aspect_ratio_max, aspect_ratio_mean, scaled_jacobian_min, scaled_jacobian_mean, nodes, triangles, quads]
      additionalProperties: false
      properties:
        mean_deviation_deg:
          $ref: '#/components/schemas/Real'
        std_deviation_deg:
          $ref: '#/components/schemas/Real'
        max_deviation_deg:
          type: number
          minimum: 0
        min_angle_deg:
          $ref: '#/components/schemas/Real'
        max_angle_deg:
          $ref: '#/components/schemas/Real'
        folded_cells:
          type: integer
          minimum: 0
        degenerate_corners:
          description: Corners with a zero-length edge (left out of the angle statistics).
          type: integer
          minimum: 0
        corners:
          type: integer
          minimum: 0
        aspect_ratio_max:
          $ref: '#/components/schemas/Real'
        aspect_ratio_mean:
          $ref: '#/components/schemas/Real'
        scaled_jacobian_min:
          $ref: '#/components/schemas/Real'
        scaled_jacobian_mean:
          $ref: '#/components/schemas/Real'
        nodes:
          type: integer
          minimum: 0
        triangles:
          type: integer
          minimum: 0
        quads:
          type: integer
          minimum: 0

    QualityReport:
      description: '`POST /v1/quality`: the surface, the cell count, whether the mesh was reoriented, and the QualitySummary fields at the top level (serde `flatten`).'
      type: object
      required: [surface, cells, reoriented, mean_deviation_deg, std_deviation_deg, max_deviation_deg, min_angle_deg, max_angle_deg, folded_cells, degenerate_corners, corners, aspect_ratio_max, aspect_ratio_mean, scaled_jacobian_min, scaled_jacobian_mean, nodes, triangles, quads]
      additionalProperties: false
      properties:
        surface:
          $ref: '#/components/schemas/SurfaceInfo'
        cells:
          type: integer
          minimum: 1
        reoriented:
          description: The mesh was clockwise as a whole and was read reversed.
          type: boolean
        mean_deviation_deg:
          $ref: '#/components/schemas/Real'
        std_deviation_deg:
          $ref: '#/components/schemas/Real'
        max_deviation_deg:
          type: number
          minimum: 0
        min_angle_deg:
          $ref: '#/components/schemas/Real'
        max_angle_deg:
          $ref: '#/components/schemas/Real'
        folded_cells:
          type: integer
          minimum: 0
        degenerate_corners:
          type: integer
          minimum: 0
        corners:
          type: integer
          minimum: 0
        aspect_ratio_max:
          $ref: '#/components/schemas/Real'
        aspect_ratio_mean:
          $ref: '#/components/schemas/Real'
        scaled_jacobian_min:
          $ref: '#/components/schemas/Real'
        scaled_jacobian_mean:
          $ref: '#/components/schemas/Real'
        nodes:
          type: integer
          minimum: 0
        triangles:
          type: integer
          minimum: 0
        quads:
          type: integer
          minimum: 0

    Report:
      description: What an adaptation reports (`api/schemas/report.schema.json`).
      type: object
      required: [surface, params, nodes, cells, reoriented, initial, final, iterations, returned_iteration, stop_reason, damped_steps, history, seconds, solver]
      additionalProperties: false
      properties:
        surface:
          $ref: '#/components/schemas/SurfaceInfo'
        params:
          $ref: '#/components/schemas/ParamsFilled'
        nodes:
          type: integer
          minimum: 1
        cells:
          type: integer
          minimum: 1
        reoriented:
          description: The input mesh was clockwise and its cells were reversed.
          type: boolean
        initial:
          $ref: '#/components/schemas/QualitySummary'
        final:
          $ref: '#/components/schemas/QualitySummary'
        iterations:
          description: Picard iterations run.
          type: integer
          minimum: 0
        returned_iteration:
          description: The iteration whose nodes were returned (0 is the input).
          type: integer
          minimum: 0
        stop_reason:
          description: '`converged` (displacement ≤ tolerance), `no_improvement` (`best`: no better iterate for `patience` iterations), `max_iterations`, `fold_guard` (a step would have folded a cell, or made one degenerate, even after damping).'
          type: string
          enum: [converged, no_improvement, max_iterations, fold_guard]
        damped_steps:
          description: Iterations whose step was damped to avoid a new fold.
          type: integer
          minimum: 0
        history:
          type: array
          items:
            $ref: '#/components/schemas/IterationRecord'
        seconds:
          type: number
          minimum: 0
        solver:
          $ref: '#/components/schemas/SolverStats'

    SolverStats:
      description: Sizes and counts of the linear algebra.
      type: object
      required: [unknowns, systems, linear, matrix_nnz, factor_nnz, colours, threads, phases]
      additionalProperties: false
      properties:
        unknowns:
          description: Free unknowns for u and for v.
          type: array
          items:
            type: integer
            minimum: 0
          minItems: 2
          maxItems: 2
        systems:
          description: Linear systems per iteration (1 when u and v share the free set, else 2).
          type: integer
          enum: [1, 2]
        linear:
          type: object
          required: [factorisations, cg_solves, cg_iterations]
          additionalProperties: false
          properties:
            factorisations:
              description: Numeric Cholesky factorisations.
              type: integer
              minimum: 0
            cg_solves:
              description: Solves done by CG (preconditioned with an earlier factor, or multigrid).
              type: integer
              minimum: 0
            cg_iterations:
              type: integer
              minimum: 0
            multigrid_setups:
              description: Full multigrid setups (aggregation, prolongators, Galerkin products).
              type: integer
              minimum: 0
            multigrid_refreshes:
              description: Multigrid refreshes (Galerkin products recomputed, aggregates kept).
              type: integer
              minimum: 0
        matrix_nnz:
          type: integer
          minimum: 0
        factor_nnz:
          type: integer
          minimum: 0
        colours:
          description: Colours of the parallel assembly.
          type: integer
          minimum: 0
        threads:
          type: integer
          minimum: 1
        phases:
          description: Wall-clock seconds by phase, summed over the run (setup once, before the first iteration).
          type: object
          required: [setup, target_metric, assembly, linear, fold_guard, quality]
          additionalProperties: false
          properties:
            setup:
              description: Topology, boundary constraints, sparsity pattern, symbolic factorisation and the initial quality.
              type: number
              minimum: 0
            target_metric:
              description: Reference positions of the target metric.
              type: number
              minimum: 0
            assembly:
              description: Metric, driving terms and element matrices.
              type: number
              minimum: 0
            linear:
              description: 'Reduced systems: refill, factorisation or preconditioned CG.'
              type: number
              minimum: 0
            fold_guard:
              description: Fold and domain checks of each new iterate, with damping.
              type: number
              minimum: 0
            quality:
              description: Surface positions and the quality of each iterate.
              type: number
              minimum: 0

    SurfaceInfo:
      description: A surface's name, formula, domain and flags.
      type: object
      required: [name, formula, domain, periodic_u, periodic_v, explicit]
      additionalProperties: false
      properties:
        name:
          description: A built-in's name, or `explicit` / `parametric`.
          type: string
        formula:
          type: string
        domain:
          $ref: '#/components/schemas/Domain'
        periodic_u:
          type: boolean
        periodic_v:
          type: boolean
        explicit:
          description: A graph z = f(u, v), the kind of surface the quadratic target metric is meant for.
          type: boolean

    SurfaceCatalog:
      description: The built-in surfaces.
      type: object
      required: [surfaces]
      additionalProperties: false
      properties:
        surfaces:
          type: array
          items:
            $ref: '#/components/schemas/SurfaceInfo'
