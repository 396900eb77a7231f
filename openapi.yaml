openapi: 3.1.0
info:
  title: pednav
  version: 0.1.0
  summary: Positioning for people walking with a foot-mounted IMU.
  description: |
    Upload a recorded walk; a job queue runs the navigation on it; the session then serves
    its metrics (the same as `pednav process --json`), its trajectory and its GeoJSON.
    Every error is RFC 9457 `application/problem+json`, 404 and 405 included, and those
    the HTTP layer answers before any route: 400 for a request line or header that is not
    HTTP/1.1, 414 for a target over 64 KiB, 431 for more than 100 headers or about 400 KiB
    of them. A query parameter that is not UTF-8 once percent-decoded (`%FF`) is 400 naming
    it. A `name` or `device` (query, metadata, reprocess, live `start`) with a control
    character or a bidirectional override or isolate (U+202A–U+202E, U+2066–U+2069) is 400.

    Limits on what a client holds (flags of `pednav serve`): a request's headers must come
    within `--header-timeout-s` (20 s) of the connection's opening or of the answer before,
    so an idle keep-alive connection is closed then too; a request body must bring 16 KiB
    (or its end) every `--body-timeout-s` (30 s), or it is answered 408; a connection over
    `--max-connections` (960, WebSockets included) is answered 503 with `Retry-After: 1`
    and closed; a key's WebSocket over `--max-sockets-per-key` (256) is answered 429.
  license:
    name: MIT
    identifier: MIT
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
paths:
  /healthz:
    get:
      operationId: healthz
      summary: Readiness, whether the service can accept work.
      description: |
        200 when the database takes a write (one small transaction that commits, and its
        file's header read anew) and has room for one more 1 MiB upload chunk (free pages,
        what `--max-db-mib` leaves of the database and its upload files, the disk's free
        space); 503 with the reason when it
        cannot: read-only, corrupt, full (how much is left, on the disk or under the cap), no
        turn at the write lock within 0.5 s, or no probe back for 3 s. The database is probed
        once a second in the background; the answer is the last probe's.
      security: []
      responses:
        "200":
          description: Healthy.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: { const: ok }
        "503": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /metrics:
    get:
      operationId: metrics
      summary: Metrics in the OpenMetrics text format, for Prometheus to scrape.
      description: |
        `pednav_http_requests_total` by method, route and status;
        `pednav_http_request_duration_seconds` by method and route. The labels come from a
        closed set, whatever clients send: the method is one of RFC 9110's or `other`, the
        route a pattern of this file or `unmatched`;
        `pednav_job_duration_seconds` by outcome (`done`, `failed`, `retried`);
        `pednav_queue_jobs` by state, read from the database at each scrape;
        `pednav_live_ack_seconds` (a live batch read to its ack written) and
        `pednav_live_commit_seconds` (one group commit of live batches). Counts and durations
        only, nothing of any session, so no key is needed.
      security: []
      responses:
        "200":
          description: The exposition, ending in `# EOF`.
          content:
            application/openmetrics-text:
              schema: { type: string }
        "500": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions:
    post:
      operationId: createSession
      summary: Upload a walk.
      description: |
        Two forms. Either the body is the walk file itself, in any format `pednav process`
        reads, and the settings are query parameters named like the CLI flags (`-` written
        `_`; a switch takes `true` or `false`). Or the body is `multipart/form-data` with
        the parts `metadata` (a JSON object of the same settings; optional), `imu` (the walk
        file) and `reference` (optional: a CSV track `t,north,east[,down]` that the metrics
        compare against, as `pednav process --reference` does); settings may then come in
        the query too (where both give one, the metadata's wins), and `fit_heading` only in
        the metadata. `fit_heading` needs the `reference` part: without it, 400, as
        everywhere `fit_heading` is asked for with no reference track.
        The header of the walk and the whole reference are checked at once (422); a bad line
        further into the walk fails the session, and its `error` names the line. The upload
        is stored before the answer. With an `Idempotency-Key`, a retry of the same upload
        answers with the session the first one made. The body streams into storage as it
        arrives (in chunks of 1 MiB), so its size costs the server no memory; with
        `Content-Encoding: gzip` it is decoded as it arrives and stored decoded, and the
        decoded size is what `--max-upload-mib` limits (413 past it, naming the limit).
        A multi-file export (Sensor Logger, phyphox, MetaWear) is uploaded as its zip
        (`application/zip`, or any raw type: a zip is told by its first bytes), stored as
        sent (`/raw` gives the zip back); its accelerometer and gyroscope files are found
        and merged on one time base. Its decoded files count against `--max-upload-mib`
        too: a zip that fits in the first MiB is checked whole at once (413 for one that
        decodes past the limit, 422 for one that holds no walk, naming the file inside
        it); a larger one is checked by its job, whose session then fails saying why.
        Its entries must be stored or deflated, not encrypted (422 naming the file and
        the method otherwise).
      parameters:
        - name: Content-Encoding
          in: header
          description: |
            `gzip` (decoded as it arrives; a body that is not gzip, or is cut short, is 422,
            as any body that is not a readable walk)
            or `identity`. Any other coding is refused, 415: at once when the request
            has `Expect: 100-continue` (the body is never sent), else after the body is
            read and dropped (within the upload limit), so the client hears why.
          schema: { enum: [gzip, identity] }
        - name: Idempotency-Key
          in: header
          description: |
            1 to 255 visible ASCII characters, unique per upload (a UUID, say). The same key
            with the same upload returns the first upload's session (`Idempotent-Replayed:
            true`), whatever its status now; with a different upload, 422.
          schema: { type: string, minLength: 1, maxLength: 255, pattern: "^[!-~]+$" }
        - { $ref: "#/components/parameters/format" }
        - { name: accel_unit, in: query, schema: { enum: [mps2, g] } }
        - name: gyro_unit
          in: query
          description: |
            Units are told, not guessed, but checked: at the first standstill |accel| near
            1 m/s² means g and near 9.8 g means m/s²; gyro noise at rest jumping by over
            0.1 rad/s from sample to sample, or swings above 20 rad/s, mean °/s, and so does
            a rate at rest that never falls below 0.2 rad/s where the layout states no unit
            (canonical CSV, `columns`; every vendor layout documents its own); a sample rate
            outside 20 Hz to 5 kHz that a `time_unit` would bring inside names it. The walk
            is then refused (422, or the session's `error`) naming the parameter to pass, as
            `gyro_unit=deg`.
          schema: { enum: [rad, deg] }
        - name: columns
          in: query
          description: |
            Declares the layout of a walk no known layout matches, as `pednav process
            --columns`: `t=Time,ax=Acc_X,ay=Acc_Y,az=Acc_Z,gx=Gyr_X,gy=Gyr_Y,gz=Gyr_Z`, header
            names (found ignoring case) or 1-based field indexes; the format is then `columns`
            (`format` must be `auto` or `columns`). Units are m/s² and rad/s unless
            `accel_unit`/`gyro_unit` say otherwise, checked at the first standstill. The server
            takes the seven in any order, with any header name; the pattern gives them in one
            order, with names of letters, digits and `_.:-`.
          schema:
            type: string
            pattern: "^t=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),ax=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),ay=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),az=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gx=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gy=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gz=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5})$"
        - name: time_unit
          in: query
          description: Unit of the time column (every known text layout is in seconds).
          schema: { enum: [s, ms, us, ns] }
        - name: delimiter
          in: query
          description: |
            Field delimiter of a `columns` layout: comma (the default), semicolon, tab, space
            (runs of spaces are one delimiter), pipe, or one ASCII character that is not a
            letter, a digit or a line end (`\t` for a tab too).
          schema:
            type: string
            pattern: '^(comma|semicolon|tab|space|pipe|\\t|[\t -/:-@\[-`{-~])$'
        - name: skip_rows
          in: query
          description: |
            Lines to drop before the header (a preamble); with `columns` of indexes only,
            before the first data row.
          schema: { type: integer, minimum: 0, maximum: 18446744073709551615, default: 0 }
        - name: rotation
          in: query
          schema: { enum: [none, auto, continuous, back-and-forth], default: auto }
        - name: rotation_rate_deg_s
          in: query
          description: Used by `continuous` and `back-and-forth`; below 10 rad/s.
          schema: { type: number, minimum: 0.001, exclusiveMaximum: 572.95, default: 6 }
        - name: rotation_span_deg
          in: query
          description: Used by `back-and-forth`.
          schema: { type: number, minimum: 0.001, maximum: 720, default: 360 }
        - { name: heading_deg, in: query, schema: { type: number, default: 0 } }
        - name: latitude_deg
          in: query
          description: Latitude of the start, for gravity, Earth rate and GeoJSON.
          schema: { type: number, minimum: -90, maximum: 90, default: 45 }
        - name: longitude_deg
          in: query
          description: Longitude of the start, for GeoJSON.
          schema: { type: number, minimum: -180, maximum: 180, default: 0 }
        - name: height_m
          in: query
          description: Ellipsoidal height of the start, for gravity and GeoJSON.
          schema: { type: number, exclusiveMinimum: -100000, exclusiveMaximum: 100000, default: 0 }
        - { name: no_earth_rate, in: query, schema: { type: boolean, default: false } }
        - { name: detector, in: query, schema: { enum: [shoe, ared, mv, mag], default: shoe } }
        - { name: detector_threshold, in: query, schema: { type: number, exclusiveMinimum: 0 } }
        - name: detector_full_weight_below
          in: query
          schema: { type: number, exclusiveMinimum: 0 }
        - name: detector_window_s
          in: query
          schema: { type: number, exclusiveMinimum: 0, maximum: 1 }
        - { name: no_smoothing, in: query, schema: { type: boolean, default: false } }
        - name: loop
          in: query
          description: |
            The walk ends where it started: `rpe_m` is then its return error. Without it (and
            without a reference track) the metrics' `closed_loop` is false and `rpe_m` is
            only the end point's distance from the start.
          schema: { type: boolean, default: false }
        - name: gyro_bias_start
          in: query
          schema: { enum: [standstill, zero], default: standstill }
        - name: gyro_bias_sigma_deg_s
          in: query
          schema: { type: number, minimum: 0 }
        - { name: name, in: query, schema: { type: string, maxLength: 200, pattern: '^[^\u0000-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*$' } }
        - { name: device, in: query, schema: { type: string, maxLength: 200, pattern: '^[^\u0000-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*$' } }
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: { type: string, contentMediaType: application/octet-stream }
          application/zip:
            schema: { type: string, contentMediaType: application/zip }
          text/csv:
            schema: { type: string }
            example: |
              t,ax,ay,az,gx,gy,gz
              0.000,0.0,0.0,-9.81,0.0,0.0,0.0
              0.005,0.0,0.0,-9.81,0.0,0.0,0.0
          text/plain:
            schema: { type: string }
          multipart/form-data:
            schema:
              type: object
              required: [imu]
              additionalProperties: false
              properties:
                metadata: { $ref: "#/components/schemas/Settings" }
                imu: { type: string, contentMediaType: application/octet-stream }
                reference: { type: string, contentMediaType: text/csv }
            encoding:
              metadata: { contentType: application/json }
              imu: { contentType: "application/octet-stream, application/zip, text/csv, text/plain" }
              reference: { contentType: "text/csv, text/plain" }
      responses:
        "202":
          description: Stored and queued (or, for a replayed Idempotency-Key, stored before).
          headers:
            Location:
              description: The session's URL.
              schema: { type: string }
            Idempotent-Replayed:
              description: "`true` when the answer is an earlier upload's session."
              schema: { const: "true" }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Session" }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "408":
          description: |
            The body stalled: less than 16 KiB of it came in `--body-timeout-s` (30 s). Nothing
            of it is stored, and the connection is closed.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "413": { $ref: "#/components/responses/Problem" }
        "415": { $ref: "#/components/responses/Problem" }
        "422": { $ref: "#/components/responses/Problem" }
        "507":
          description: |
            The server's storage is full (its disk, or the cap `serve --max-db-mib` sets):
            nothing of the upload is stored; the detail says storage is full. The rest of the
            body is read and dropped (within the upload limit) before this answer, so a client
            still sending hears it. Try again later.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
    get:
      operationId: listSessions
      summary: The caller's sessions, newest first.
      parameters:
        - name: status
          in: query
          schema: { enum: [live, queued, running, done, failed] }
        - name: device
          in: query
          description: Only sessions uploaded with exactly this `device`.
          schema: { type: string }
        - name: name
          in: query
          description: Only sessions uploaded with exactly this `name`.
          schema: { type: string }
        - name: created_after
          in: query
          description: Only sessions created at or after this instant (RFC 3339).
          schema: { type: string, format: date-time }
        - name: created_before
          in: query
          description: Only sessions created before this instant (RFC 3339).
          schema: { type: string, format: date-time }
        - name: cursor
          in: query
          description: The previous page's `next_cursor`; anything else (empty, not hex) is 400.
          schema: { type: string, pattern: "^[0-9a-fA-F]{1,64}$" }
        - name: limit
          in: query
          schema: { type: integer, minimum: 1, maximum: 200, default: 50 }
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema:
                type: object
                required: [sessions, next_cursor]
                properties:
                  sessions:
                    type: array
                    items: { $ref: "#/components/schemas/Session" }
                  next_cursor: { type: [string, "null"] }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}:
    get:
      operationId: getSession
      summary: One session, its settings, status, timings and metrics.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "200":
          description: The session.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Session" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
    delete:
      operationId: deleteSession
      summary: Delete a session and everything stored for it (upload, results, job).
      description: |
        A live walk is deleted at once: its device and watchers hear `cancelled` and their
        WebSockets close with 1000.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "204":
          description: Deleted.
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409":
          description: The session is being processed; delete it once it is done or failed.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/raw:
    get:
      operationId: getRaw
      summary: The upload, byte for byte; a live walk's samples as CSV.
      description: |
        Streamed a chunk (1 MiB) at a time with its `Content-Length`, each chunk read from
        storage on its own, so many large reads at once neither hold the file in memory
        nor keep small requests waiting. (A gzip upload is given back decoded, as stored.)

        A live walk has no file: its stored samples are rendered, on this request, as the
        canonical CSV (header `t,ax,ay,az,gx,gy,gz`, then one line a sample that was
        acknowledged, exact repeats left out) in the units its `start` declared, each number
        the shortest decimal that reads back as the same `f64`. It is sent in chunks of about
        64 KiB without a `Content-Length`. Processed with those units, it gives the session's
        results.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "200":
          description: The walk file as it was uploaded, or a live walk's samples as CSV.
          content:
            application/octet-stream:
              schema: { type: string, format: binary }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/reprocess:
    post:
      operationId: reprocessSession
      summary: Run the stored upload again, with new settings.
      description: |
        The body, if any, is a JSON object of settings laid over the session's own (the
        upload's query or metadata): a field given replaces it, `null` takes it back to its
        default, the rest stay; `name` and `device` may change too. The session's
        results and metrics go, it is `queued` again and `runs` counts one more. A session
        being processed answers 409; `fit_heading` for a session uploaded without a
        reference track, 400.
      parameters:
        - { $ref: "#/components/parameters/id" }
      requestBody:
        required: false
        content:
          application/json:
            schema: { $ref: "#/components/schemas/Settings" }
      responses:
        "202":
          description: Queued again.
          headers:
            Location:
              description: The session's URL.
              schema: { type: string }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Session" }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "413": { $ref: "#/components/responses/Problem" }
        "415": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/trajectory:
    get:
      operationId: getTrajectory
      summary: The track of a done session, as JSON points (GeoJSON for that Accept).
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/every" }
      responses:
        "200":
          description: Every `every`-th sample, and the last.
          content:
            application/json:
              schema:
                type: object
                required: [session_id, every, points]
                properties:
                  session_id: { type: string }
                  every: { type: integer }
                  points:
                    type: array
                    items: { $ref: "#/components/schemas/Point" }
            application/geo+json:
              schema: { $ref: "#/components/schemas/FeatureCollection" }
            application/gpx+xml:
              schema: { type: string, description: "As trajectory.gpx." }
            application/vnd.google-earth.kml+xml:
              schema: { type: string, description: "As trajectory.kml." }
            text/csv:
              schema: { type: string, description: "As trajectory.csv." }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/trajectory.geojson:
    get:
      operationId: getGeojson
      summary: The track of a done session as an RFC 7946 FeatureCollection.
      description: |
        The path as a LineString, then one Point per footfall; positions are
        [longitude, latitude, height] on WGS84, from the upload's start point.
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/every" }
      responses:
        "200":
          description: The FeatureCollection.
          content:
            application/geo+json:
              schema: { $ref: "#/components/schemas/FeatureCollection" }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/biases:
    get:
      operationId: getBiases
      summary: The gyro bias estimates over a done session's walk, with their 1σ.
      description: |
        The gyro columns of what `pednav process --out` writes to `biases.csv`, at every
        `stride`-th sample (a power of two, chosen so that 1,000 to 2,000 rows remain) and
        at the last, whose row is the final estimate the metrics report. Results stored
        before the series was kept answer 409 until the session is reprocessed.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "200":
          description: The series, in columns.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/BiasSeries" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/trajectory.gpx:
    get:
      operationId: getGpx
      summary: The track of a done session as GPX 1.1.
      description: |
        The path as one `trk` with `ele` and `time` at each point, the footfalls as `wpt`
        before it. Times are the session's created_at plus walk time (a recording carries
        walk time only). Needs the start point: a session uploaded without `latitude_deg`
        and `longitude_deg` answers 409 saying so. Also `GET /trajectory` with
        `Accept: application/gpx+xml`.
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/every" }
      responses:
        "200":
          description: The GPX document (an attachment named ID.gpx).
          content:
            application/gpx+xml:
              schema: { type: string }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/trajectory.kml:
    get:
      operationId: getKml
      summary: The track of a done session as KML 2.2.
      description: |
        A Folder of footfall Placemarks (Point, TimeStamp), then the path as a LineString
        Placemark; coordinates lon,lat,height. Needs the start point (409 without, as for
        GPX). Also `GET /trajectory` with `Accept: application/vnd.google-earth.kml+xml`.
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/every" }
      responses:
        "200":
          description: The KML document (an attachment named ID.kml).
          content:
            application/vnd.google-earth.kml+xml:
              schema: { type: string }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/sessions/{id}/trajectory.csv:
    get:
      operationId: getCsv
      summary: The track and footfalls of a done session as CSV, in local metres.
      description: |
        RFC 4180 with CRLF line ends and the header
        `session,name,device,kind,index,t,north,east,down`: a `path` row per point given
        (index is the sample), then a `footfall` row per footfall (index is the footfall).
        Name and device are guarded against spreadsheet formula injection: a value
        starting with `=`, `+`, `-`, `@`, tab or CR gets a leading `'`. Needs no start
        point. Also `GET /trajectory` with `Accept: text/csv`.
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/every" }
      responses:
        "200":
          description: The CSV (an attachment named ID.csv).
          content:
            text/csv:
              schema: { type: string }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
  /v1/live:
    get:
      operationId: liveDevice
      summary: Stream a walk live (WebSocket, subprotocol pednav.v1).
      description: |
        A WebSocket (RFC 6455) with the subprotocol `pednav.v1`; JSON text messages, each
        with a `type`, one schema per message under `components/schemas`: the device sends
        `LiveStart`, then `LiveSamples` batches (or each as a binary frame: seq as a
        little-endian i64, then each sample as seven little-endian f64), then `LiveEnd` or
        `LiveCancel`; after a dropped connection `LiveResume`. The server answers with
        `LiveStarted`, `LiveAck` (once the batch is on disk), `LivePosition` (at every
        footfall and, while moving, at the first sample of each tenth of a second of walk
        time, following its batch's ack), `LiveResumed`, `LiveEnded` (the session is then
        processed as an upload), `LiveCancelled` and `LiveError` (a bad message; the walk
        goes on). `LiveStart` declares the sample units with `accel_unit`, `gyro_unit` and
        `time_unit` (no `format`, `columns`, `delimiter` or `skip_rows`: live rows are always
        [t, ax, ay, az, gx, gy, gz]). A batch passes the checks of an uploaded file before its
        ack (finite, under 50 g and 50 rad/s, time increasing, a rate of 20 Hz to 5 kHz from
        the walk's first 11 samples on, the units at the first standstill), or none of it is
        taken and `LiveError` names the walk's sample and the start field that fixes it
        (`"gyro_unit":"deg"`); `LiveAck`'s `dropped` counts the rows identical to the row
        before them, left out as an upload leaves them out. Close codes: 1000 after `ended` or `cancelled`, and the answer to a
        client's Close frame; 1009 a message over 1 MiB; 4001 the filter refused the walk
        (the session is failed); 4003 another connection resumed the walk (on another
        node, with several on one database: the reason says so); 4008 fell more
        than 1,024 messages behind the walk; 4010 nothing heard for 45 s (the server pings
        every 15 s); 4029 fifty bad messages in a row; 4401 the key was revoked
        (within a second of `pednav keys revoke`); 4507 the server could not store what the
        device sent (its storage is full, or another storage fault): a `LiveError` says so
        first, it is not counted as a bad message, and the walk waits for a `resume` as
        after a dropped connection.
      parameters:
        - { $ref: "#/components/parameters/subprotocol" }
      responses:
        "101": { description: Switching to the WebSocket protocol pednav.v1. }
        "400":
          $ref: "#/components/responses/Problem"
          description: A WebSocket upgrade that does not offer the subprotocol `pednav.v1`.
        "401": { $ref: "#/components/responses/Problem" }
        "426":
          $ref: "#/components/responses/Problem"
          description: Not a WebSocket upgrade (a plain GET, say).
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
        "429":
          description: The key has `--max-sockets-per-key` (256) WebSockets open.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
  /v1/sessions/{id}/live:
    get:
      operationId: liveWatch
      summary: Watch a walk live (WebSocket, subprotocol pednav.v1).
      description: |
        First the positions so far (`LivePosition`), then each new one, then `LiveEnded` or
        `LiveCancelled` and a close with 1000 (at once for a walk that is not under way).
        Only the owner's keys may watch: with `Authorization`, or, from a browser, with a
        ticket from `POST /v1/sessions/{id}/live/ticket`. A watcher that fell more than
        1,024 messages behind the walk is closed with 4008; it never slows the walk. The
        server pings every 15 s and closes a watcher silent for 45 s with 4010; one whose
        socket takes nothing for 10 s is dropped. A client's Close frame is answered. A
        watcher of a revoked key is closed with 4401 within a second, and the key's tickets
        open nothing. With several nodes on one database, a walk is watched on the node that
        holds it: elsewhere (or once the walk moves to another node) the watcher is closed
        with 4004, to ask for a new ticket, whose `url` is that node's.
      security:
        - bearer: []
        - {}
      parameters:
        - { $ref: "#/components/parameters/id" }
        - { $ref: "#/components/parameters/subprotocol" }
        - name: ticket
          in: query
          description: A one-use ticket, instead of the Authorization header.
          schema: { type: string }
      responses:
        "101": { description: Switching to the WebSocket protocol pednav.v1. }
        "400":
          $ref: "#/components/responses/Problem"
          description: A WebSocket upgrade that does not offer the subprotocol `pednav.v1`.
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "426":
          $ref: "#/components/responses/Problem"
          description: Not a WebSocket upgrade (a plain GET, say).
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
        "429":
          description: The key has `--max-sockets-per-key` (256) WebSockets open.
          content:
            application/problem+json:
              schema: { $ref: "#/components/schemas/Problem" }
  /v1/sessions/{id}/live/ticket:
    post:
      operationId: liveTicket
      summary: A one-use ticket to watch the session from a browser, good for 60 s.
      description: |
        At most 100 unused tickets per owner: a new one then replaces that owner's oldest. A
        handshake that fails (not a WebSocket upgrade) does not use the ticket up. Tickets
        are kept in the database: any node of several on one database takes one, and the
        `url` is the node that holds the walk.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "201":
          description: The ticket, and the URL to open with it.
          content:
            application/json:
              schema:
                type: object
                required: [ticket, expires_in_s, url]
                properties:
                  ticket: { type: string }
                  expires_in_s: { type: integer }
                  url:
                    type: string
                    format: uri
                    description: |
                      The absolute WebSocket URL to open, `ws://HOST/v1/sessions/{id}/live?ticket=…`
                      for the host the request was sent to (`wss://` when a proxy says, with
                      `X-Forwarded-Proto: https`, that it took the request over TLS); for a
                      walk another node holds, that node's `--public-url` (`wss://` for an
                      `https://` one).
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "405": { $ref: "#/components/responses/MethodNotAllowed" }
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: A key from `pednav keys create`.
  parameters:
    subprotocol:
      name: Sec-WebSocket-Protocol
      in: header
      required: true
      description: Must offer `pednav.v1` (alone or among others, comma-separated).
      schema: { type: string, pattern: "^(.*,)? *pednav\\.v1 *(,.*)?$" }
    id:
      name: id
      in: path
      required: true
      schema: { type: string }
    every:
      name: every
      in: query
      schema: { type: integer, minimum: 1, maximum: 1000000000, default: 1 }
    format:
      name: format
      in: query
      schema: { enum: [auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect, px4, movella, xsens, shimmer, sensorlogger, phyphox, metawear, columns], default: auto }
  responses:
    Problem:
      description: RFC 9457 problem details.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
    MethodNotAllowed:
      description: |
        The path does not take this method (the server answers so for any method but the
        ones described on the path); `Allow` and the `detail` list the ones it takes.
      headers:
        Allow:
          required: true
          schema: { type: string }
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
  schemas:
    # The live protocol (pednav.v1): one schema per message, `x-from` the side that sends
    # it. tests/it/live_spec.rs checks each against the messages the server sends and takes.
    LiveStart:
      x-from: device
      description: |
        Begin a walk. `settings` are the upload's (`Settings`), `accel_unit`, `gyro_unit` and
        `time_unit` declaring the sample units; neither `format`, `columns`, `delimiter` nor
        `skip_rows` (the rows have one layout), nor `fit_heading` (there is no reference
        track).
      type: object
      additionalProperties: false
      required: [type]
      properties:
        type: { const: start }
        settings: { $ref: "#/components/schemas/Settings" }
    LiveSamples:
      x-from: device
      description: |
        One batch, `seq` 1, 2, 3, … without gaps; at most 2,000 rows
        `[t, ax, ay, az, gx, gy, gz]` in the units `start` declared. A batch resent after a
        drop is acknowledged again and not counted twice.
      type: object
      additionalProperties: false
      required: [type, seq, samples]
      properties:
        type: { const: samples }
        seq: { type: integer, minimum: 1 }
        samples:
          type: array
          maxItems: 2000
          items: { type: array, minItems: 7, maxItems: 7, items: { type: number } }
    LiveEnd:
      x-from: device
      description: The walk is over; before any sample it cancels the walk, as `cancel` does.
      type: object
      additionalProperties: false
      required: [type]
      properties:
        type: { const: end }
    LiveCancel:
      x-from: device
      description: |
        Drop the walk: the session fails with "cancelled by its device" and nothing is
        processed; the device and the watchers hear `cancelled`.
      type: object
      additionalProperties: false
      required: [type]
      properties:
        type: { const: cancel }
    LiveResume:
      x-from: device
      description: |
        Take up a walk after a dropped connection (or a server restart). With `after_t`, the
        time of the last position the device heard, every position after it comes again.
      type: object
      additionalProperties: false
      required: [type, session_id]
      properties:
        type: { const: resume }
        session_id: { type: string }
        after_t: { type: [number, "null"] }
    LiveStarted:
      x-from: server
      description: The answer to `start`.
      type: object
      additionalProperties: false
      required: [type, session_id]
      properties:
        type: { const: started }
        session_id: { type: string }
    LiveAck:
      x-from: server
      description: |
        Batch `seq` is stored on disk; `dropped` of its rows were identical to the row before
        them and left out, as an upload leaves them out. A batch resent under a seq already
        acknowledged is acknowledged again if it carries the same samples; with other
        samples it is answered with an `error` (and not stored): new samples take the next
        seq.
      type: object
      additionalProperties: false
      required: [type, seq, dropped]
      properties:
        type: { const: ack }
        seq: { type: integer }
        dropped: { type: integer, minimum: 0 }
    LivePosition:
      x-from: server
      description: |
        Where the foot is: local NED from the start [m] and WGS84. At every footfall and,
        while moving, at the first sample of each tenth of a second of walk time; a batch's
        positions follow its ack.
      type: object
      additionalProperties: false
      required: [type, t, north, east, down, lat, lon, stationary, steps]
      properties:
        type: { const: position }
        t: { type: number }
        north: { type: number }
        east: { type: number }
        down: { type: number }
        lat: { type: number }
        lon: { type: number }
        stationary: { type: boolean }
        steps: { type: integer }
    LiveResumed:
      x-from: server
      description: The answer to `resume`; send from `last_seq + 1` on.
      type: object
      additionalProperties: false
      required: [type, session_id, last_seq]
      properties:
        type: { const: resumed }
        session_id: { type: string }
        last_seq: { type: integer }
    LiveEnded:
      x-from: server
      description: After the last position; the session is then processed as an upload.
      type: object
      additionalProperties: false
      required: [type, session_id]
      properties:
        type: { const: ended }
        session_id: { type: string }
    LiveCancelled:
      x-from: server
      description: The walk was cancelled by its device, or its session deleted.
      type: object
      additionalProperties: false
      required: [type, session_id, reason]
      properties:
        type: { const: cancelled }
        session_id: { type: string }
        reason: { type: string }
    LiveError:
      x-from: server
      description: A bad message, and why; the walk goes on without it.
      type: object
      additionalProperties: false
      required: [type, detail]
      properties:
        type: { const: error }
        detail: { type: string }
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type: { type: string }
        title: { type: string }
        status: { type: integer }
        detail: { type: string }
    Session:
      type: object
      required: [id, status, runs, settings, start, created_at, metrics]
      properties:
        id: { type: string }
        name: { type: [string, "null"] }
        device: { type: [string, "null"] }
        status: { enum: [live, queued, running, done, failed] }
        error: { type: [string, "null"] }
        runs:
          type: integer
          description: Times queued, 1 for the upload and one more per reprocess.
        settings:
          type: object
          description: Every walk setting the job runs with, named like the parameters.
        start:
          type: object
          required: [latitude_deg, longitude_deg, height_m, given]
          properties:
            latitude_deg: { type: number }
            longitude_deg: { type: number }
            height_m: { type: number }
            given:
              type: boolean
              description: |
                Did the upload give latitude_deg and longitude_deg? Without them the start
                is the defaults, trajectory.gpx and .kml answer 409, and the page draws the
                walk in local metres.
        created_at: { type: string, format: date-time }
        started_at: { type: [string, "null"], format: date-time }
        finished_at: { type: [string, "null"], format: date-time }
        metrics:
          type: [object, "null"]
          description: What `pednav process --json` prints for the same file and settings.
    Settings:
      type: object
      description: |
        The upload's settings as JSON, named like its query parameters, and `fit_heading`
        (fit the initial heading before comparing with the reference track, as `pednav
        process --fit-heading`; without a reference track it is refused, 400). `null` is
        "not given".
      additionalProperties: false
      properties:
        format: { enum: [auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect, px4, movella, xsens, shimmer, sensorlogger, phyphox, metawear, columns, null] }
        accel_unit: { enum: [mps2, g, null] }
        gyro_unit: { enum: [rad, deg, null] }
        # As the query parameters of the same names (the patterns are stricter than the server).
        columns:
          type: [string, "null"]
          pattern: '^t=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),ax=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),ay=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),az=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gx=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gy=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5}),gz=([A-Za-z_][A-Za-z0-9_.:-]*|[1-9][0-9]{0,5})$'
        time_unit: { enum: [s, ms, us, ns, null] }
        delimiter:
          type: [string, "null"]
          pattern: '^(comma|semicolon|tab|space|pipe|\\t|[\t -/:-@\[-`{-~])$'
        skip_rows: { type: [integer, "null"], minimum: 0, maximum: 18446744073709551615 }
        rotation: { enum: [none, auto, continuous, back-and-forth, null] }
        rotation_rate_deg_s: { type: [number, "null"], minimum: 0.001, exclusiveMaximum: 572.95 }
        rotation_span_deg: { type: [number, "null"], minimum: 0.001, maximum: 720 }
        heading_deg: { type: [number, "null"] }
        latitude_deg: { type: [number, "null"], minimum: -90, maximum: 90 }
        longitude_deg: { type: [number, "null"], minimum: -180, maximum: 180 }
        height_m: { type: [number, "null"], exclusiveMinimum: -100000, exclusiveMaximum: 100000 }
        no_earth_rate: { type: [boolean, "null"] }
        detector: { enum: [shoe, ared, mv, mag, null] }
        detector_threshold: { type: [number, "null"], exclusiveMinimum: 0 }
        detector_full_weight_below: { type: [number, "null"], exclusiveMinimum: 0 }
        detector_window_s: { type: [number, "null"], exclusiveMinimum: 0, maximum: 1 }
        no_smoothing: { type: [boolean, "null"] }
        loop: { type: [boolean, "null"] }
        gyro_bias_start: { enum: [standstill, zero, null] }
        gyro_bias_sigma_deg_s: { type: [number, "null"], minimum: 0 }
        fit_heading: { type: [boolean, "null"] }
        name: { type: [string, "null"], maxLength: 200, pattern: '^[^\u0000-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*$' }
        device: { type: [string, "null"], maxLength: 200, pattern: '^[^\u0000-\u001F\u007F-\u009F\u202A-\u202E\u2066-\u2069]*$' }
    Point:
      type: object
      required: [t, north, east, down, lat, lon, height]
      properties:
        t: { type: number }
        north: { type: number }
        east: { type: number }
        down: { type: number }
        lat: { type: number }
        lon: { type: number }
        height: { type: number }
    BiasSeries:
      type: object
      required: [stride, t, gyro_bias_deg_s, gyro_bias_sigma_deg_s]
      properties:
        stride: { type: integer, minimum: 1, description: Samples between two rows. }
        t: { type: array, items: { type: number }, description: "Walk time [s]." }
        gyro_bias_deg_s:
          type: array
          description: "The estimate about the sensor's x, y, z [°/s], one per t."
          items: { type: array, items: { type: number }, minItems: 3, maxItems: 3 }
        gyro_bias_sigma_deg_s:
          type: array
          description: "Its 1σ [°/s], one per t."
          items: { type: array, items: { type: number }, minItems: 3, maxItems: 3 }
    FeatureCollection:
      type: object
      required: [type, features]
      properties:
        type: { const: FeatureCollection }
        features:
          type: array
          items:
            type: object
            required: [type, geometry, properties]
            properties:
              type: { const: Feature }
              geometry: { type: [object, "null"] }
              properties: { type: object }
