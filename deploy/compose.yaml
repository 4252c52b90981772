# The comanip cell as a compose stack (docker-compose 1.29 or `docker compose`), as it runs across two machines:
# the `cell` network is the cell PC (router, sim standing in for the robot, sensing, ergonomics, driver,
# recorder), the `workstation` network the planning workstation (planner, intent, dashboard). The router is on
# both, as the cell PC's router is the one endpoint the workstation reaches. Every service is a zenoh client of
# the router over mutual TLS with its own certificate (deploy/certs.sh), and the router's access control decides
# who may publish what (deploy/zenoh/router.json5).
#
#   deploy/up.sh                 # certificates, image, then `docker-compose up -d`; see deploy/README.md
#   docker-compose -f deploy/compose.yaml --profile dashboard up -d    # with the dashboard (an .rrd on the volume)
#
# Settings (environment): COMANIP_IMAGE (default comanip:local), COMANIP_CERTS (certificate folder, default
# deploy/certs), COMANIP_SIM_CONFIG (a file of deploy/config/, default sim.toml), COMANIP_CELL (default cell1).

x-service: &service
  image: ${COMANIP_IMAGE:-comanip:local}
  restart: unless-stopped
  environment:
    COMANIP_ZENOH_CONFIG: /etc/comanip/zenoh/client.json5
    COMANIP_CELL: ${COMANIP_CELL:-cell1}
  depends_on:
    router:
      condition: service_healthy
  stop_grace_period: 10s

x-health: &health
  interval: 5s
  timeout: 4s
  retries: 3
  start_period: 20s

services:
  router:
    image: ${COMANIP_IMAGE:-comanip:local}
    restart: unless-stopped
    command: ["--zenoh-config", "/etc/comanip/zenoh/router.json5", "router"]
    environment:
      COMANIP_CELL: ${COMANIP_CELL:-cell1}
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/router:/certs:ro
    networks: [cell, workstation]
    # The router answers as a client of itself would see it: its own liveliness token over TLS.
    healthcheck:
      test: ["CMD", "comanip", "--zenoh-config", "/etc/comanip/zenoh/client.json5", "-e", "tls/localhost:7447",
             "services", "--expect", "router", "--wait", "3"]
      interval: 2s
      timeout: 4s
      retries: 10
      start_period: 10s

  sim:
    <<: *service
    # Standing in for the robot, its F/T sensor and the person; a real cell runs the robot's bridge here.
    command: ["run", "sim", "--config", "/etc/comanip/config/${COMANIP_SIM_CONFIG:-sim.toml}"]
    # The scenario starts once the cell listens (a robot would not wait; its driver would).
    depends_on:
      router: { condition: service_healthy }
      sensing: { condition: service_healthy }
      ergonomics: { condition: service_healthy }
      driver: { condition: service_healthy }
      recorder: { condition: service_healthy }
      intent: { condition: service_healthy }
      planner: { condition: service_healthy }
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/sim:/certs:ro
    networks: [cell]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "sim", "--wait", "3"]

  sensing:
    <<: *service
    command: ["run", "sensing", "--config", "/etc/comanip/config/sensing.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/sensing:/certs:ro
    networks: [cell]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "sensing", "--wait", "3"]

  ergonomics:
    <<: *service
    command: ["run", "ergonomics", "--config", "/etc/comanip/config/ergonomics.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/ergonomics:/certs:ro
    networks: [cell]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "ergonomics", "--wait", "3"]

  driver:
    <<: *service
    command: ["run", "driver", "--config", "/etc/comanip/config/driver.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/driver:/certs:ro
    networks: [cell]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "driver", "--wait", "3"]

  recorder:
    <<: *service
    command: ["run", "recorder", "--config", "/etc/comanip/config/recorder.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/recorder:/certs:ro
      - recordings:/recordings
    networks: [cell]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "recorder", "--wait", "3"]

  # The workstation.
  intent:
    <<: *service
    command: ["run", "intent", "--config", "/etc/comanip/config/intent.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/intent:/certs:ro
    networks: [workstation]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "intent", "--wait", "3"]

  planner:
    <<: *service
    command: ["run", "planner", "--config", "/etc/comanip/config/planner.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/planner:/certs:ro
    networks: [workstation]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "planner", "--wait", "3"]

  dashboard:
    <<: *service
    profiles: [dashboard]
    command: ["run", "dashboard", "--config", "/etc/comanip/config/dashboard.toml"]
    volumes:
      - ./config:/etc/comanip/config:ro
      - ./zenoh:/etc/comanip/zenoh:ro
      - ${COMANIP_CERTS:-./certs}/dashboard:/certs:ro
      - recordings:/recordings
    networks: [workstation]
    healthcheck:
      <<: *health
      test: ["CMD", "comanip", "services", "--expect", "dashboard", "--wait", "3"]

networks:
  # Internal: nothing in the stack needs the outside world, and nothing outside reaches in.
  cell:
    internal: true
  workstation:
    internal: true

volumes:
  recordings:
