# The cell PC of a two-machine cell (deploy/README.md): an override of deploy/compose.yaml that opens the router's
# TLS port to the site network, so the workstation can connect. Start the cell PC's half with
#   docker-compose -p comanip -f deploy/compose.yaml -f deploy/site/cell-pc.yaml \
#       up -d router sensing ergonomics driver recorder
# then, once the workstation's planner and intent are up, the simulated robot (a real cell: the robot's bridge)
#   docker-compose -p comanip -f deploy/compose.yaml -f deploy/site/cell-pc.yaml up -d --no-deps sim
# Only the router is reachable from outside, on 7447 over mutual
# TLS; the services stay on the internal `cell` network.
services:
  router:
    ports:
      - "${CELL_PC_LISTEN:-0.0.0.0}:7447:7447"
    networks: [cell, site]

networks:
  # The router's way out to the site network (published port); `cell` itself stays internal.
  site: {}
