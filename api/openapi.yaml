openapi: 3.1.0
info:
  title: uavtrack service
  version: 0.1.0
  license:
    name: MIT OR Apache-2.0
  description: |
    Detects and tracks drones in thermal video. A *stream* is one camera: create it, send it frames
    (HTTP or WebSocket) or let the server pull a `source`, and watch its results on the events
    WebSocket. Every error answers `{"error": {"code", "message"}}` (schema `Error`).

    Authentication: when tokens are configured (`server.auth.tokens` or the `UAVTRACK_TOKENS`
    environment variable), every `/v1` route needs `Authorization: Bearer TOKEN`; WebSockets may
    pass `?access_token=TOKEN` instead. Health and metrics are open unless configured otherwise.

    Deny by default (docs/security.md): a stream's `source` may name only files under the
    operator's `server.sources.allowed_roots` and URLs matching `server.sources.allowed_urls`
    (none by default); its `detector` a model NAME of the models folder,
    `server.default_detector`, an entry of `server.allowed_detectors`, or `replay:DIR` under the
    roots. Anything else answers 403 `not_allowed`, the same whether a path exists or not. A
    request with an `Origin` header other than the service's own or one of
    `server.allowed_origins` answers 403 `origin_not_allowed` (WebSocket handshakes included).
    With auth off, a request whose `Host` is a name other than `localhost`, an entry of
    `server.allowed_hosts` or an allowed origin's host (IP addresses pass) answers 403
    `host_not_allowed`: DNS rebinding would otherwise make another site's page same-origin.

    Restarts: with `server.state_dir`, streams created here are saved and come back after a
    restart or a crash with their definitions, ids and sources; `[[streams]]` of the config start
    with the server. A stream's `seq` goes on from where it was (numbers reserved but not used
    before a crash are skipped: a subscriber resuming with `?since=` gets a `gap` for them and
    for anything lost), and its track ids continue above every id it reported. Tracker state
    (the tracks themselves), queued frames and the replay buffer start afresh.

    WebSocket messages are JSON text; their schemas are in `events.schema.json` beside this file
    (`$defs`: frame, present, absent, new, update, end, source, dropped, error, stream_end, hello,
    gap, lagged, ingest_error, ingest_header).
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
paths:
  /healthz:
    get:
      summary: The process is alive.
      security: []
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties:
                  status: {const: ok}
  /readyz:
    get:
      summary: Ready to take streams and frames (worker pool up, server.default_detector loaded, not shutting down).
      security: []
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Ready"}
        "503":
          description: Not ready (the default detector is loading or failed to load, or shutting down).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Ready"}
  /metrics:
    get:
      summary: Prometheus metrics (text exposition format); on a separate port when server.metrics_bind is set.
      security: []
      responses:
        "200":
          description: Metrics.
          content:
            text/plain:
              schema: {type: string}
  /:
    get:
      summary: The web page (embedded; pick a stream, see boxes and a small fps/latency chart).
      security: []
      responses:
        "200":
          description: HTML.
          content:
            text/html:
              schema: {type: string}
  /ui/app.js:
    get:
      summary: The web page's script.
      security: []
      responses:
        "200":
          description: JavaScript.
          content:
            text/javascript:
              schema: {type: string}
  /ui/style.css:
    get:
      summary: The web page's style sheet.
      security: []
      responses:
        "200":
          description: CSS.
          content:
            text/css:
              schema: {type: string}
  /openapi.yaml:
    get:
      summary: This document.
      security: []
      responses:
        "200":
          description: YAML.
          content:
            application/yaml:
              schema: {type: string}
  /v1/streams:
    get:
      summary: All streams.
      responses:
        "200":
          description: Streams sorted by id.
          content:
            application/json:
              schema:
                type: object
                required: [streams]
                properties:
                  streams:
                    type: array
                    items: {$ref: "#/components/schemas/Stream"}
        "401": {$ref: "#/components/responses/Error"}
    post:
      summary: Create a stream.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/StreamCreate"}
      responses:
        "201":
          description: Created; `Location` names it.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Stream"}
        "400":
          description: "Bad definition: unknown keys (`unknown_keys`, all named), bad values, unknown detector or tracker, missing source."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403":
          description: "The source or detector is not allowed by the operator, or does not exist (`not_allowed`); another site's page (`origin_not_allowed`); with auth off, a host name the operator did not allow (`host_not_allowed`)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "429":
          description: server.limits.streams reached (`too_many_streams`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/streams/{id}:
    parameters:
      - {$ref: "#/components/parameters/StreamId"}
    get:
      summary: One stream (config, stats, state).
      responses:
        "200":
          description: The stream.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Stream"}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
    delete:
      summary: Delete a stream; queued frames finish, its tracks end (absent/end messages), subscribers get stream_end and a close frame.
      responses:
        "204":
          description: Deleted.
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
  /v1/streams/{id}/frames:
    parameters:
      - {$ref: "#/components/parameters/StreamId"}
    post:
      summary: Send one frame.
      description: |
        Body: `image/jpeg`, `image/png` (8- or 16-bit grey, or colour: kept in colour unless no
        pixel has colour, or made grey when source.video_pixel_format is gray), or raw grey `application/octet-stream` with
        `X-Frame-Format: gray8|gray16le`, `X-Frame-Width`, `X-Frame-Height`.
        `X-Frame-Id` (optional) must be contiguous per stream: the first may be any value, then each
        the previous + 1; a gap or the same id with other content is 409, an exact retry of the last
        frame returns its result again (header `X-Frame-Retry: true`).
      parameters:
        - name: async
          in: query
          required: false
          description: "true: answer 202 once queued; the result goes to subscribers only."
          schema: {type: string, enum: ["true", "false", "1", "0"]}
        - {name: X-Frame-Format, in: header, required: false, schema: {type: string, enum: [gray8, gray16le]}}
        - {name: X-Frame-Width, in: header, required: false, schema: {type: integer, minimum: 1}}
        - {name: X-Frame-Height, in: header, required: false, schema: {type: integer, minimum: 1}}
        - {name: X-Frame-Id, in: header, required: false, schema: {type: integer, minimum: 0}}
        - {name: X-Frame-Timestamp, in: header, required: false, description: Seconds., schema: {type: number}}
      requestBody:
        required: true
        content:
          image/jpeg:
            schema: {type: string, format: binary}
          image/png:
            schema: {type: string, format: binary}
          application/octet-stream:
            schema: {type: string, format: binary}
      responses:
        "200":
          description: The frame's result (the `frame` message as published).
          content:
            application/json:
              schema: {$ref: "./events.schema.json#/$defs/frame"}
        "202":
          description: Queued (async=true).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Queued"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "413":
          description: Body over server.limits.body_bytes, or frame over the width/height/pixel limits.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "429":
          description: The stream's queue is full (`queue_full`); retry after `Retry-After` seconds.
          headers:
            Retry-After:
              schema: {type: integer}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "500": {$ref: "#/components/responses/Error"}
        "503":
          description: >-
            The server is not ready, or the stream has failed (`stream_failed`: its pipeline
            failed and could not be rebuilt; delete the stream and create it again).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
  /v1/streams/{id}/frame.jpg:
    parameters:
      - {$ref: "#/components/parameters/StreamId"}
    get:
      summary: The stream's last processed frame as JPEG (for the web page).
      responses:
        "200":
          description: JPEG; `X-Frame-Index` is its frame index.
          content:
            image/jpeg:
              schema: {type: string, format: binary}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
  /v1/streams/{id}/ingest:
    parameters:
      - {$ref: "#/components/parameters/StreamId"}
    get:
      summary: WebSocket ingest.
      description: |
        Binary messages are frames. A JSON text message (`events.schema.json#/$defs/ingest_header`:
        `format`, `width`, `height`, `frame_id`, `timestamp`) may precede a binary frame and applies to
        it alone; without one the frame must be JPEG or PNG. Text replies, in order, one per frame:
        the `frame` message, or `ingest_error`. A full queue follows server.limits.overflow
        (drop_oldest: the oldest waiting frame is dropped and its reply is an error `dropped`;
        reject: the new frame's reply is `queue_full`).
      responses:
        "101": {description: Switching to WebSocket.}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
  /v1/streams/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/StreamId"}
    get:
      summary: WebSocket of the stream's messages.
      description: |
        First `hello` (with `next_seq`), then with `?since=SEQ` the stream's messages after SEQ still
        in the replay buffer (server.replay_buffer), preceded by a `gap` if some are gone, then live
        messages. A subscriber that falls behind skips messages and is sent `lagged`. Ends with
        `stream_end` and a close frame (1000 deleted, 1001 shutdown).
      parameters:
        - name: since
          in: query
          required: false
          schema: {type: integer, minimum: 0}
        - {$ref: "#/components/parameters/AccessToken"}
      responses:
        "101": {description: Switching to WebSocket.}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
        "429":
          description: server.limits.subscribers_per_stream reached (`too_many_subscribers`).
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
  /v1/events:
    get:
      summary: WebSocket of every stream's messages (each with its own stream's seq; no since).
      parameters:
        - {$ref: "#/components/parameters/AccessToken"}
      responses:
        "101": {description: Switching to WebSocket.}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "429": {$ref: "#/components/responses/Error"}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  parameters:
    StreamId:
      name: id
      in: path
      required: true
      schema: {type: string, pattern: "^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$"}
    AccessToken:
      name: access_token
      in: query
      required: false
      description: The bearer token, for WebSocket clients that cannot set headers.
      schema: {type: string}
  responses:
    Error:
      description: An error.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  schemas:
    Error:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error:
          type: object
          required: [code, message]
          additionalProperties: false
          properties:
            code: {$ref: "./events.schema.json#/$defs/error_code"}
            message: {type: string}
    Ready:
      type: object
      required: [ready, default_detector, phase, workers, streams]
      additionalProperties: false
      properties:
        ready: {type: boolean}
        default_detector:
          type: object
          required: [spec, status]
          additionalProperties: false
          properties:
            spec: {type: string, description: "server.default_detector (\"\" = none)."}
            status: {enum: [none, loading, ready, failed]}
            classes: {type: array, items: {type: string}, description: "ready: the model's class names (empty for replay)."}
            error: {type: string, description: "failed: why it cannot be loaded."}
        phase: {enum: [running, draining, closing]}
        workers: {type: integer, minimum: 0}
        streams: {type: integer, minimum: 0}
    Queued:
      type: object
      required: [stream, status]
      additionalProperties: false
      properties:
        stream: {type: string}
        frame_id: {type: integer, minimum: 0}
        status: {enum: [queued, duplicate]}
    StreamCreate:
      type: object
      additionalProperties: false
      description: Unknown keys (here and in `config`) are a 400 that names them all.
      properties:
        id: {type: string, pattern: "^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$", description: "Default: s1, s2, ..."}
        name: {type: string, description: "Sequence name the detector uses (replay reads DIR/NAME.txt); default: the id."}
        tracker: {type: string, description: "Default: pipeline.tracker (mdtc)."}
        detector: {type: string, description: "A detector spec: `auto` (the operator's onnx.model for grey frames, onnx.colour_model for colour frames), a model NAME of the models folder (uavdet_ir, yolox_nano, ...), replay:DIR under server.sources.allowed_roots, or an entry of server.allowed_detectors; default: server.default_detector (auto)."}
        input_size: {type: string, description: "Input-size policy: native or WxH (detector.input_size)."}
        target_classes: {type: array, items: {type: string}, description: "mdtc.target_classes."}
        config:
          type: object
          description: 'Per-stream overrides of the config, by section ({"mdtc": {"det_thresh": 0.3}}, {"soar": {"policy": "learned"}} for an adaptive detector input size) or dotted key ({"mdtc.det_thresh": 0.3}); not server, source or onnx (set by the operator only: programs, model folders).'
        source: {type: string, description: "Video file or image folder under server.sources.allowed_roots, or an rtsp:// http:// https:// rtmp:// udp:// tcp:// srt:// URL matching server.sources.allowed_urls, pulled by the server through ffmpeg (nothing is allowed by default: 403 not_allowed). A live URL that fails, ends, or sends no data for source.network_timeout_s (a stalled camera) is retried with backoff (server.sources); the stream's source status and `source` messages say why."}
        pace: {enum: [realtime, max], description: "realtime: at the source's rate, a full queue follows server.limits.overflow; max: as fast as processed, nothing dropped."}
        loop: {type: boolean, description: "Restart a file source at its end."}
        fps: {type: number, exclusiveMinimum: 0, description: "Frame rate for realtime pacing when the source has none (image folders; default 25)."}
    Stream:
      type: object
      required: [id, name, tracker, detector, input_size, target_classes, created_at, state, error, target, source, config, stats]
      additionalProperties: false
      properties:
        id: {type: string}
        name: {type: string}
        tracker: {type: string}
        detector: {type: string}
        input_size: {type: string}
        target_classes: {type: array, items: {type: string}}
        created_at: {type: number, description: Unix time (s).}
        state: {enum: [running, closing, failed]}
        error: {type: [string, "null"]}
        target: {enum: [present, absent, unknown], description: Single-target streams' current report.}
        source:
          oneOf:
            - type: "null"
            - type: object
              required: [url, pace, loop, status, message, attempts, frames, frame_rate]
              additionalProperties: false
              properties:
                url: {type: string}
                pace: {enum: [realtime, max]}
                loop: {type: boolean}
                status: {enum: [starting, running, ended, failed, retrying, stopped]}
                message: {type: [string, "null"]}
                attempts: {type: integer, minimum: 0}
                frames: {type: integer, minimum: 0}
                frame_rate: {type: [number, "null"], description: "The source's fps (declared, else the video's once it opened; null until then or when it has none): realtime pacing and the ByteTrack-family buffers follow it, as in the CLI."}
        config:
          type: object
          description: "The stream's effective config sections a stream may set (the operator's source, onnx and server sections are not shown)."
          required: [pipeline, detector, mdtc]
        stats:
          type: object
          required: [received, processed, dropped, queued, fps, last_frame_id, subscribers, next_seq]
          additionalProperties: false
          properties:
            received: {type: integer, minimum: 0}
            processed: {type: integer, minimum: 0}
            dropped:
              type: object
              additionalProperties: {type: integer, minimum: 0}
              required: [queue_full, queue_full_oldest, decode_error, pipeline_error, stream_deleted, shutdown]
            queued: {type: integer, minimum: 0}
            fps: {type: number, minimum: 0}
            last_frame_id: {type: [integer, "null"]}
            subscribers: {type: integer, minimum: 0}
            next_seq: {type: integer, minimum: 1}
