# The workstation of a two-machine cell (deploy/README.md): an override of deploy/compose.yaml whose services
# connect to the cell PC's router at tls/$CELL_PC:7447 instead of a local one. Start with
#   CELL_PC=cellpc.example.org docker-compose -p comanip -f deploy/compose.yaml -f deploy/site/workstation.yaml \
#       up -d --no-deps planner intent          # + dashboard with --profile dashboard
# CELL_PC must be a name or address the router's certificate lists (deploy/certs.sh ROUTER_SANS).
x-connect: &connect
  COMANIP_CONNECT: "tls/${CELL_PC:?set CELL_PC to the cell PC's name or address}:7447"

services:
  planner:
    environment: *connect
    networks: [site]
  intent:
    environment: *connect
    networks: [site]
  dashboard:
    environment: *connect
    networks: [site]

networks:
  # Not internal: the workstation's services reach the cell PC over the site network.
  site: {}
