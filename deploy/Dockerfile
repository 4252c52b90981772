# The comanip image: the host-built release binary on a Debian bookworm base with its runtime libraries.
# Built by deploy/build.sh from a small context it stages (the binary, the bundled model, deploy/config and
# deploy/zenoh); nothing is compiled here.
#   BASE=comanip-base:bookworm (default): made locally by deploy/base-image.sh, for machines without a registry.
#   --build-arg BASE=debian:bookworm-slim: any bookworm image from a registry; the runtime packages are
#   installed when the base lacks them.
ARG BASE=comanip-base:bookworm
FROM ${BASE}
# libbullet3.24: the Bullet libraries in double precision the simulator links (libBullet*-float64.so.3.24).
RUN if ! ldconfig -p | grep -q 'libBulletDynamics-float64.so.3.24'; then \
        apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libbullet3.24 \
        && rm -rf /var/lib/apt/lists/*; \
    fi
COPY comanip /usr/local/bin/comanip
COPY models/ /opt/comanip/models/
COPY config/ /etc/comanip/config/
COPY zenoh/ /etc/comanip/zenoh/
# Fails the build when a library the binary links is missing from the base.
RUN ! ldd /usr/local/bin/comanip | grep 'not found' && comanip --version
ENV COMANIP_ZENOH_CONFIG=/etc/comanip/zenoh/client.json5
WORKDIR /var/lib/comanip
ENTRYPOINT ["comanip"]
CMD ["--help"]
