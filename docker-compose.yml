# paper-sim as containers, one per corral process: written by `corral compose topologies/paper-sim.toml`
# (corral/commands/compose.py says why each setting; generate it again rather than edit it).
# docker-compose up --build   (the dashboard: http://127.0.0.1:8080/?token=..., its URL in `docker-compose logs dashboard`)
x-corral: &corral
  build:
    context: "."
    args: {ZENOH_VERSION: "1.10.2"}
  image: "corral:0.1.0"
  init: true
  restart: "on-failure"
  depends_on: ["router"]
  networks: ["swarm"]
  volumes: ["./topologies:/scenarios:ro", "runs:/runs"]

services:
  router:
    image: "eclipse/zenoh:1.10.2"
    init: true
    restart: "on-failure"
    networks: ["swarm"]
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting", "--rest-http-port", "none", "--cfg",
              "transport/link/tx/lease:1000"]
  plant:
    <<: *corral
    restart: "no"
    command: ["plant", "/scenarios/paper-sim.toml", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--clock", "realtime", "--duration", "20.0",
              "--summary-out", "/runs/plant.json"]
  agent-1:
    <<: *corral
    command: ["agent", "/scenarios/paper-sim.toml", "--id", "1", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--clock", "realtime"]
  agent-2:
    <<: *corral
    command: ["agent", "/scenarios/paper-sim.toml", "--id", "2", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--clock", "realtime"]
  agent-3:
    <<: *corral
    command: ["agent", "/scenarios/paper-sim.toml", "--id", "3", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--clock", "realtime"]
  agent-4:
    <<: *corral
    command: ["agent", "/scenarios/paper-sim.toml", "--id", "4", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--listen", "tcp/0.0.0.0:0", "--clock", "realtime"]
  recorder:
    <<: *corral
    command: ["record", "/scenarios/paper-sim.toml", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--out", "/runs/paper-sim-compose.mcap"]
  dashboard:
    <<: *corral
    networks: ["swarm", "dashboard"]
    ports: ["127.0.0.1:8080:8080"]
    command: ["dashboard", "/scenarios/paper-sim.toml", "--swarm", "paper-sim-compose", "--connect",
              "tcp/router:7447", "--host", "0.0.0.0", "--port", "8080", "--clock", "realtime"]

networks:
  swarm: {internal: true}
  dashboard: {}

volumes:
  runs: {}
