openapi: 3.1.0
info:
  title: varimesh
  version: 0.1.0
  description: |
    Variational geometry processing as a service. Upload an input, submit a job of
    one of the registered kinds, follow its progress, download the result
    (Draco by default). Every error is an RFC 9457 problem+json body. The
    endpoints that take query parameters refuse ones they do not list (400,
    code invalid_query, naming the parameter), so a misspelt one is not ignored.
    When the daemon has tokens configured, every /v1 request needs
    `Authorization: Bearer <token>`; jobs, inputs and results are visible only to
    the token that created them.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
paths:
  /healthz:
    get:
      summary: Liveness probe
      security: []
      responses:
        '200': {description: The process is alive, content: {application/json: {schema: {type: object}}}}
  /readyz:
    get:
      summary: Readiness probe (storage open, recovery done, not draining)
      security: []
      responses:
        '200': {description: Ready, content: {application/json: {schema: {type: object}}}}
        '503': {$ref: '#/components/responses/Problem'}
  /metrics:
    get:
      summary: Prometheus text exposition (queue depth, running jobs, jobs by state, requests, latencies)
      security: []
      responses:
        '200': {description: Metrics, content: {text/plain: {schema: {type: string}}}}
  /v1/openapi.yaml:
    get:
      summary: This document
      security: []
      responses:
        '200': {description: The OpenAPI document, content: {application/yaml: {schema: {type: string}}}}
  /v1/kinds:
    get:
      summary: Registered job kinds with their parameter schemas
      responses:
        '200':
          description: Kinds
          content:
            application/json:
              schema:
                type: object
                properties:
                  kinds:
                    type: array
                    items:
                      type: object
                      properties:
                        name: {type: string}
                        summary: {type: string}
                        params: {type: object, description: JSON Schema of the parameters}
        '401': {$ref: '#/components/responses/Problem'}
  /v1/inputs:
    post:
      summary: Upload an input file (raw body). The format is sniffed from the content, or named by ?format=.
      parameters:
        - {name: format, in: query, required: false, schema: {type: string, enum: [off, obj, ply, stl, xyz, pwn, drc, mesh]}}
      requestBody:
        required: true
        content:
          application/octet-stream: {schema: {type: string, format: binary}}
      responses:
        '201':
          description: Stored
          headers: {Location: {schema: {type: string}}}
          content: {application/json: {schema: {$ref: '#/components/schemas/Input'}}}
        '400': {$ref: '#/components/responses/Problem'}
        '401': {$ref: '#/components/responses/Problem'}
        '413': {$ref: '#/components/responses/Problem'}
        '422': {$ref: '#/components/responses/Problem'}
  /v1/inputs/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: Input metadata
      responses:
        '200': {description: Input, content: {application/json: {schema: {$ref: '#/components/schemas/Input'}}}}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/jobs:
    post:
      summary: Submit a job
      requestBody:
        required: true
        content:
          application/json: {schema: {$ref: '#/components/schemas/JobRequest'}}
      responses:
        '202':
          description: Accepted; the job is queued
          headers: {Location: {schema: {type: string}, description: /v1/jobs/{id}}}
          content: {application/json: {schema: {$ref: '#/components/schemas/Job'}}}
        '400': {$ref: '#/components/responses/Problem'}
        '401': {$ref: '#/components/responses/Problem'}
        '413': {$ref: '#/components/responses/Problem'}
        '422':
          description: Invalid kind, parameters (field params.<name>), unknown input (field input), or an input the kind cannot process (with line/element)
          content: {application/problem+json: {schema: {$ref: '#/components/schemas/Problem'}}}
        '503':
          description: The queue is full; retry after the number of seconds in Retry-After
          headers: {Retry-After: {schema: {type: integer}}}
          content: {application/problem+json: {schema: {$ref: '#/components/schemas/Problem'}}}
    get:
      summary: List jobs, newest first, with paging
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 500, default: 50}}
        - {name: before, in: query, description: cursor from the previous page's next, schema: {type: integer}}
        - {name: state, in: query, schema: {$ref: '#/components/schemas/JobState'}}
        - {name: kind, in: query, schema: {type: string}}
      responses:
        '200':
          description: A page of jobs
          content:
            application/json:
              schema:
                type: object
                properties:
                  jobs: {type: array, items: {$ref: '#/components/schemas/Job'}}
                  next: {type: [integer, 'null'], description: pass as ?before= for the next page}
        '400': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: Job status, progress, figures, timings, statistics, error
      responses:
        '200': {description: Job, content: {application/json: {schema: {$ref: '#/components/schemas/Job'}}}}
        '404': {$ref: '#/components/responses/Problem'}
    delete:
      summary: Cancel a job (queued or running). Finished jobs are left as they are.
      responses:
        '200': {description: Job after the cancel request, content: {application/json: {schema: {$ref: '#/components/schemas/Job'}}}}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/events:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: Progress as Server-Sent Events (event types progress, state, end); ends when the job ends
      responses:
        '200': {description: Event stream, content: {text/event-stream: {schema: {type: string}}}}
        '404': {$ref: '#/components/responses/Problem'}
  /v1/jobs/{id}/result:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - {name: format, in: query, schema: {type: string, enum: [drc, obj, ply, off, stl, xyz, pwn, mesh, vtu, msh], default: drc}}
      - {name: artifact, in: query, description: which result of the job (see Job.artifacts), schema: {type: string, default: mesh}}
      - {name: quantization, in: query, description: Draco position quantization bits (0 = lossless), schema: {type: integer, minimum: 0, maximum: 30, default: 14}}
      - {name: compression_level, in: query, schema: {type: integer, minimum: 0, maximum: 10, default: 7}}
      - {name: normal_quantization, in: query, description: Draco normal quantization bits (0 = lossless), schema: {type: integer, minimum: 0, maximum: 30, default: 10}}
    get:
      summary: Download a result, streamed with chunked transfer encoding
      responses:
        '200':
          description: The result (drc, ply binary as application/octet-stream; obj, off, xyz, pwn, mesh, msh as text/plain; stl as model/stl; vtu as application/xml)
          content:
            application/octet-stream: {schema: {type: string, format: binary}}
            text/plain: {schema: {type: string}}
            model/stl: {schema: {type: string, format: binary}}
            application/xml: {schema: {type: string}}
        '400': {$ref: '#/components/responses/Problem'}
        '404': {$ref: '#/components/responses/Problem'}
        '409': {$ref: '#/components/responses/Problem'}
        '422': {$ref: '#/components/responses/Problem'}
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer}
  responses:
    Problem:
      description: An error (RFC 9457)
      content:
        application/problem+json: {schema: {$ref: '#/components/schemas/Problem'}}
  schemas:
    Problem: {$ref: './schemas/problem.json'}
    JobState:
      type: string
      enum: [queued, running, succeeded, failed, cancelled]
    Input:
      type: object
      required: [id, size, sha256, format]
      properties:
        id: {type: string}
        size: {type: integer}
        sha256: {type: string}
        format: {type: string}
        geometry: {type: string, enum: [points, surface, volume]}
        vertices: {type: integer}
        faces: {type: integer}
        created: {type: string, format: date-time}
    JobRequest:
      type: object
      required: [kind, input]
      additionalProperties: false
      properties:
        kind: {type: string, description: one of the kinds below}
        input: {type: string, description: an input id from POST /v1/inputs}
        params: {type: object, description: parameters of the kind, validated against its schema}
      # The parameters of each job kind, by kind name:
      x-kinds:
        inspect: {$ref: './schemas/inspect.params.json'}
        approximate: {$ref: './schemas/approximate.params.json'}
        reconstruct: {$ref: './schemas/reconstruct.params.json'}
        tetmesh: {$ref: './schemas/tetmesh.params.json'}
        quadrangulate: {$ref: './schemas/quadrangulate.params.json'}
    Job:
      type: object
      required: [id, kind, state]
      properties:
        id: {type: string}
        kind: {type: string}
        input: {type: string}
        params: {type: object}
        state: {$ref: '#/components/schemas/JobState'}
        stage: {type: string}
        fraction: {type: number, minimum: 0, maximum: 1}
        figures: {type: object, additionalProperties: {type: number}}
        history: {type: object, description: per-figure series reported over the run (e.g. energy per iteration)}
        attempts: {type: integer}
        timings: {type: object, properties: {created: {type: string}, started: {type: string}, finished: {type: string}, queued_seconds: {type: number}, run_seconds: {type: number}, stages: {type: object}}}
        statistics: {type: object, description: quality statistics of the kind}
        artifacts: {type: array, items: {type: object, properties: {name: {type: string}, size: {type: integer}, geometry: {type: string}, polygons: {type: boolean, description: faces of degree > 3 (Draco downloads triangulate them)}, formats: {type: array, items: {type: string}}}}}
        error: {$ref: '#/components/schemas/Problem'}
