openapi: 3.1.0
info:
  title: pednav
  version: 0.1.0
  summary: Positioning for people walking with a foot-mounted IMU.
  description: |
    Upload a recorded walk; a job queue runs the navigation on it; the session then serves
    its metrics (the same as `pednav process --json`), its trajectory and its GeoJSON.
    Every error is RFC 9457 `application/problem+json`, 404 and 405 included.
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
      summary: The server is up and its database answers.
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
  /metrics:
    get:
      operationId: metrics
      summary: Metrics in the OpenMetrics text format, for Prometheus to scrape.
      description: |
        `pednav_http_requests_total` by method, route and status;
        `pednav_http_request_duration_seconds` by method and route;
        `pednav_job_duration_seconds` by outcome (`done`, `failed`, `retried`);
        `pednav_queue_jobs` by state, read from the database at each scrape. Counts and
        durations only, nothing of any session, so no key is needed.
      security: []
      responses:
        "200":
          description: The exposition, ending in `# EOF`.
          content:
            application/openmetrics-text:
              schema: { type: string }
        "500": { $ref: "#/components/responses/Problem" }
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
        the metadata.
        The header of the walk and the whole reference are checked at once (422); a bad line
        further into the walk fails the session, and its `error` names the line. The upload
        is stored before the answer. With an `Idempotency-Key`, a retry of the same upload
        answers with the session the first one made.
      parameters:
        - name: Idempotency-Key
          in: header
          description: |
            1 to 255 visible ASCII characters, unique per upload (a UUID, say). The same key
            with the same upload returns the first upload's session (`Idempotent-Replayed:
            true`), whatever its status now; with a different upload, 422.
          schema: { type: string, minLength: 1, maxLength: 255, pattern: "^[!-~]+$" }
        - { $ref: "#/components/parameters/format" }
        - { name: accel_unit, in: query, schema: { enum: [mps2, g] } }
        - { name: gyro_unit, in: query, schema: { enum: [rad, deg] } }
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
        - name: gyro_bias_start
          in: query
          schema: { enum: [standstill, zero], default: standstill }
        - name: gyro_bias_sigma_deg_s
          in: query
          schema: { type: number, minimum: 0 }
        - { name: name, in: query, schema: { type: string, maxLength: 200 } }
        - { name: device, in: query, schema: { type: string, maxLength: 200 } }
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: { type: string, contentMediaType: application/octet-stream }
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
              imu: { contentType: "application/octet-stream, text/csv, text/plain" }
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
        "413": { $ref: "#/components/responses/Problem" }
        "415": { $ref: "#/components/responses/Problem" }
        "422": { $ref: "#/components/responses/Problem" }
    get:
      operationId: listSessions
      summary: The caller's sessions, newest first.
      parameters:
        - name: status
          in: query
          schema: { enum: [queued, running, done, failed] }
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
          description: The previous page's `next_cursor`.
          schema: { type: string }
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
    delete:
      operationId: deleteSession
      summary: Delete a session and everything stored for it (upload, results, job).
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
  /v1/sessions/{id}/raw:
    get:
      operationId: getRaw
      summary: The upload, byte for byte.
      parameters:
        - { $ref: "#/components/parameters/id" }
      responses:
        "200":
          description: The walk file as it was uploaded.
          content:
            application/octet-stream:
              schema: { type: string, format: binary }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
  /v1/sessions/{id}/reprocess:
    post:
      operationId: reprocessSession
      summary: Run the stored upload again, with new settings.
      description: |
        The body, if any, is a JSON object of settings laid over the session's own (the
        upload's query or metadata): a field given replaces it, `null` takes it back to its
        default, the rest stay; `name` and `device` may change too. The session's
        results and metrics go, it is `queued` again and `runs` counts one more. A session
        being processed answers 409.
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
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "409": { $ref: "#/components/responses/Problem" }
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
  /v1/live:
    get:
      operationId: liveDevice
      summary: Stream a walk live (WebSocket, subprotocol pednav.v1).
      description: |
        A WebSocket (RFC 6455) with the subprotocol `pednav.v1`; JSON text messages, each
        with a `type`. Device → server: `start` {settings: the upload's settings as JSON,
        `accel_unit` and `gyro_unit` declaring the sample units; no `format`}; `samples`
        {seq: 1, 2, 3, … without gaps, samples: [[t, ax, ay, az, gx, gy, gz], …] (at most
        2000)}, or the same batch as a binary frame (seq as a little-endian i64, then each
        sample as seven little-endian f64); `end`; `resume` {session_id, after_t (optional: the time of the last
        position the device heard)} after a dropped connection. Server → device: `started`
        {session_id}; `ack` {seq} once the batch is stored on disk (a batch resent after a
        drop is acknowledged again and not counted twice); `position` {t, north, east, down,
        lat, lon, stationary, steps} at every footfall and at least ten times a second of
        walk time while moving, following the ack of its batch; `resumed` {session_id,
        last_seq}, then with after_t every position after it; `ended` {session_id}, after
        the last position, and the session is then processed as an upload; `error`
        {detail}. Where the stream cannot go on the server closes with a code: 4001 the
        filter refused the walk (the session is failed), 4003 another connection resumed the
        walk, 4008 the device fell more than 1024 positions behind, 4010 nothing heard for
        45 s, 4029 fifty bad messages in a row. The server pings every 15 s.
      parameters:
        - { $ref: "#/components/parameters/subprotocol" }
      responses:
        "101": { description: Switching to the WebSocket protocol pednav.v1. }
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "426": { $ref: "#/components/responses/Problem" }
  /v1/sessions/{id}/live:
    get:
      operationId: liveWatch
      summary: Watch a walk live (WebSocket, subprotocol pednav.v1).
      description: |
        First the positions so far, then each new one, then `ended` (at once for a walk
        that is not under way). Only the owner's keys may watch: with `Authorization`, or,
        from a browser, with a ticket from `POST /v1/sessions/{id}/live/ticket`. A watcher
        more than 1024 messages behind is closed with 4008; it never slows the walk. The
        server pings every 15 s and closes a watcher silent for 45 s with 4010; one whose
        socket takes nothing for 10 s is dropped.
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
        "400": { $ref: "#/components/responses/Problem" }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
        "426": { $ref: "#/components/responses/Problem" }
  /v1/sessions/{id}/live/ticket:
    post:
      operationId: liveTicket
      summary: A one-use ticket to watch the session from a browser, good for 60 s.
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
                  url: { type: string }
        "401": { $ref: "#/components/responses/Problem" }
        "404": { $ref: "#/components/responses/Problem" }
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
      schema: { enum: [auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect], default: auto }
  responses:
    Problem:
      description: RFC 9457 problem details.
      content:
        application/problem+json:
          schema: { $ref: "#/components/schemas/Problem" }
  schemas:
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
        status: { enum: [queued, running, done, failed] }
        error: { type: [string, "null"] }
        runs:
          type: integer
          description: Times queued, 1 for the upload and one more per reprocess.
        settings:
          type: object
          description: Every walk setting the job runs with, named like the parameters.
        start:
          type: object
          required: [latitude_deg, longitude_deg, height_m]
          properties:
            latitude_deg: { type: number }
            longitude_deg: { type: number }
            height_m: { type: number }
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
        process --fit-heading`; it needs the `reference` part). `null` is "not given".
      additionalProperties: false
      properties:
        format: { enum: [auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect, null] }
        accel_unit: { enum: [mps2, g, null] }
        gyro_unit: { enum: [rad, deg, null] }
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
        gyro_bias_start: { enum: [standstill, zero, null] }
        gyro_bias_sigma_deg_s: { type: [number, "null"], minimum: 0 }
        fit_heading: { type: [boolean, "null"] }
        name: { type: [string, "null"], maxLength: 200 }
        device: { type: [string, "null"], maxLength: 200 }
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
