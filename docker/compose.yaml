# A clearmon plant on one Docker host (see docs/deploy.md).
#
#   export CLEARMON_API_TOKEN=$(python3 -c 'import secrets; print(secrets.token_urlsafe(24))')
#   docker compose -f docker/compose.yaml up --build
#   curl -H "Authorization: Bearer $CLEARMON_API_TOKEN" http://127.0.0.1:8000/api/machines
#
# Topology: every clearmon process is a Zenoh *client* of one router; nothing talks
# peer-to-peer and nothing but the API is reachable from the host.
#
#   synth (one-shot) --dataset volume--> simulator-gearbox --+
#                                        simulator-spur ----+--> router <--+-- monitor-gearbox (MCAP volume)
#                                                                          +-- monitor-spur    (MCAP volume)
#                                                                          +-- api --> 127.0.0.1:8000
#
# The two monitors are sharded by the key expression of the frames they subscribe to
# (`--sensors`): one per machine here. A machine can be split by sensor the same way
# (`--sensors acc1` / `--sensors acc2`, one monitor id and volume each): the API takes each
# bearing's trend from the monitor that holds it.
#
# Variables (all optional except the token):
#   CLEARMON_API_TOKEN  bearer token of the API (required: it binds 0.0.0.0 in its container)
#   CLEARMON_API_PORT   host port of the API on 127.0.0.1 (default 8000)
#   CLEARMON_IMAGE      image tag built and used by every clearmon service (default clearmon:0.1.0)
#   SYNTH_RECORDS       hourly records of the synthesized run-to-failure dataset (default 838)
#   REPLAY_RATE         dataset replay speed-up against sample time (default 60)

name: clearmon-plant

x-clearmon: &clearmon
  image: ${CLEARMON_IMAGE:-clearmon:0.1.0}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true
  restart: unless-stopped
  # a monitor drains its queue (up to 10 s) and closes its MCAP files on SIGTERM
  stop_grace_period: 30s
  read_only: true
  tmpfs:
    - /tmp
  cap_drop:
    - ALL
  security_opt:
    - no-new-privileges:true
  networks:
    - plant

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh-router.json5:/etc/zenoh/router.json5:ro
    environment:
      RUST_LOG: info
    # no `ports:`: the router is reachable only inside the compose network
    expose:
      - "7447"
    restart: unless-stopped
    networks:
      - plant

  # One-shot: write the demo run-to-failure dataset into the `dataset` volume (kept across
  # runs: a dataset already there is reused; `docker volume rm` it to synthesize anew).
  synth:
    <<: *clearmon
    restart: "no"
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        test -f /var/lib/clearmon/dataset/huddersfield-2stage/manifest.json ||
        exec clearmon synth --machine huddersfield-2stage --records ${SYNTH_RECORDS:-838}
        --out /var/lib/clearmon/dataset/huddersfield-2stage
    volumes:
      - dataset:/var/lib/clearmon/dataset

  # Replays the dataset once (hourly timestamps kept, pace REPLAY_RATE x sample time).
  simulator-gearbox:
    <<: *clearmon
    restart: on-failure
    command:
      - simulate
      - --machine
      - huddersfield-2stage
      - --source
      - dataset
      - --dataset
      - /var/lib/clearmon/dataset/huddersfield-2stage
      - --rate
      - "${REPLAY_RATE:-60}"
      - --wait-s
      - "120"
      - --mode
      - client
      - --connect
      - tcp/router:7447
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - dataset:/var/lib/clearmon/dataset:ro
    depends_on:
      synth:
        condition: service_completed_successfully
      router:
        condition: service_started
      monitor-gearbox:
        condition: service_started

  # The 14-DOF physics model of the paper's spur rig, live at real time (both sensors).
  simulator-spur:
    <<: *clearmon
    command:
      - simulate
      - --machine
      - paper-spur
      - --source
      - physics
      - --clearance-um
      - "30"
      - --rate
      - realtime
      - --wait-s
      - "120"
      - --mode
      - client
      - --connect
      - tcp/router:7447
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    depends_on:
      router:
        condition: service_started
      monitor-spur:
        condition: service_started

  monitor-gearbox:
    <<: *clearmon
    command:
      - monitor
      - --machine
      - huddersfield-2stage
      - --monitor-id
      - monitor-gearbox
      - --sensors
      - clearmon/huddersfield-2stage/*/frames
      - --log-dir
      - /var/lib/clearmon/logs
      - --mode
      - client
      - --connect
      - tcp/router:7447
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - mcap-gearbox:/var/lib/clearmon/logs
    depends_on:
      router:
        condition: service_started

  monitor-spur:
    <<: *clearmon
    command:
      - monitor
      - --machine
      - paper-spur
      - --monitor-id
      - monitor-spur
      - --sensors
      - clearmon/paper-spur/*/frames
      - --log-dir
      - /var/lib/clearmon/logs
      - --mode
      - client
      - --connect
      - tcp/router:7447
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - mcap-spur:/var/lib/clearmon/logs
    depends_on:
      router:
        condition: service_started

  api:
    <<: *clearmon
    command:
      - api
      - --host
      - 0.0.0.0
      - --port
      - "8000"
      - --mode
      - client
      - --connect
      - tcp/router:7447
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    environment:
      # read by `clearmon api` when --token is not given; guards everything but /healthz
      CLEARMON_API_TOKEN: ${CLEARMON_API_TOKEN:?set CLEARMON_API_TOKEN (the API binds 0.0.0.0 in its container)}
    ports:
      - "127.0.0.1:${CLEARMON_API_PORT:-8000}:8000"
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 30s
    networks:
      - plant
      - edge
    depends_on:
      router:
        condition: service_started

networks:
  # Zenoh traffic: internal, no route out of the host.
  plant:
    internal: true
  # Only the API is on it, for its published port.
  edge: {}

volumes:
  dataset:
  mcap-gearbox:
  mcap-spur:
