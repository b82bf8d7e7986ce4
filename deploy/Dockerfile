# varimesh daemon image. Build from the repository root:
#   docker build -f deploy/Dockerfile -t varimesh .
FROM debian:12 AS build
WORKDIR /src
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN scripts/install-deps.sh
COPY . .
RUN scripts/build.sh release varimeshd varimesh

FROM debian:12 AS runtime
# The same script, so the runtime has every shared library the binaries link.
COPY scripts/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh && rm /tmp/install-deps.sh \
 && useradd --system --uid 10001 --home-dir /var/lib/varimesh --create-home varimesh
COPY --from=build /src/build/release/server/varimeshd /usr/local/bin/varimeshd
COPY --from=build /src/build/release/client/varimesh /usr/local/bin/varimesh
USER varimesh
VOLUME ["/var/lib/varimesh"]
EXPOSE 8080
# Listening beyond loopback requires tokens: mount a file and point
# VARIMESH_TOKENS_FILE at it, or set VARIMESH_TOKENS.
ENV VARIMESH_DATA_DIR=/var/lib/varimesh VARIMESH_BIND=0.0.0.0 VARIMESH_PORT=8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s CMD ["varimesh", "health"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["varimeshd"]
CMD ["--drain-seconds", "30"]
