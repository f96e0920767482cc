# The plant of compose.yaml, secured (see docs/deploy.md, "A secured plant"):
#
#   docker/secure-setup.sh        # credentials and Zenoh configs into docker/secrets/
#   export CLEARMON_API_TOKEN=$(python3 -c 'import secrets; print(secrets.token_urlsafe(24))')
#   docker compose -f docker/compose.yaml -f docker/compose.secure.yaml up --build -d
#   curl --cacert docker/secrets/tls/ca.pem -H "Authorization: Bearer $CLEARMON_API_TOKEN" \
#        https://127.0.0.1:8000/api/machines
#
# Every Zenoh link is TLS with mutual TLS (tls/router:7447), every process logs in with its
# own password, and the router drops whatever the role of the sender does not allow
# (docker/plant-identities.toml). Each container mounts the CA, its own key and certificate
# and its own Zenoh config (over the image's /etc/clearmon/zenoh-client.json5), nothing of
# another identity. The commands are those of compose.yaml without --mode/--connect: mode,
# endpoint and credentials come from the mounted file. The API serves HTTPS.

services:
  router:
    volumes:
      - ./secrets/router.json5:/etc/zenoh/router.json5:ro
      - ./secrets/tls/ca.pem:/etc/zenoh/tls/ca.pem:ro
      - ./secrets/tls/router.pem:/etc/zenoh/tls/router.pem:ro
      - ./secrets/tls/router.key:/etc/zenoh/tls/router.key:ro
      - ./secrets/tls/router.users:/etc/zenoh/tls/router.users:ro

  simulator-gearbox:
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
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - ./secrets/simulator-gearbox.json5:/etc/clearmon/zenoh-client.json5:ro
      - ./secrets/tls/ca.pem:/etc/clearmon/tls/ca.pem:ro
      - ./secrets/tls/simulator-gearbox.pem:/etc/clearmon/tls/simulator-gearbox.pem:ro
      - ./secrets/tls/simulator-gearbox.key:/etc/clearmon/tls/simulator-gearbox.key:ro

  simulator-spur:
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
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - ./secrets/simulator-spur.json5:/etc/clearmon/zenoh-client.json5:ro
      - ./secrets/tls/ca.pem:/etc/clearmon/tls/ca.pem:ro
      - ./secrets/tls/simulator-spur.pem:/etc/clearmon/tls/simulator-spur.pem:ro
      - ./secrets/tls/simulator-spur.key:/etc/clearmon/tls/simulator-spur.key:ro

  monitor-gearbox:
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
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - ./secrets/monitor-gearbox.json5:/etc/clearmon/zenoh-client.json5:ro
      - ./secrets/tls/ca.pem:/etc/clearmon/tls/ca.pem:ro
      - ./secrets/tls/monitor-gearbox.pem:/etc/clearmon/tls/monitor-gearbox.pem:ro
      - ./secrets/tls/monitor-gearbox.key:/etc/clearmon/tls/monitor-gearbox.key:ro

  monitor-spur:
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
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - ./secrets/monitor-spur.json5:/etc/clearmon/zenoh-client.json5:ro
      - ./secrets/tls/ca.pem:/etc/clearmon/tls/ca.pem:ro
      - ./secrets/tls/monitor-spur.pem:/etc/clearmon/tls/monitor-spur.pem:ro
      - ./secrets/tls/monitor-spur.key:/etc/clearmon/tls/monitor-spur.key:ro

  api:
    command:
      - api
      - --host
      - 0.0.0.0
      - --port
      - "8000"
      - --tls-cert
      - /etc/clearmon/tls/api.pem
      - --tls-key
      - /etc/clearmon/tls/api.key
      - --zenoh-config
      - /etc/clearmon/zenoh-client.json5
    volumes:
      - ./secrets/api.json5:/etc/clearmon/zenoh-client.json5:ro
      - ./secrets/tls/ca.pem:/etc/clearmon/tls/ca.pem:ro
      - ./secrets/tls/api.pem:/etc/clearmon/tls/api.pem:ro
      - ./secrets/tls/api.key:/etc/clearmon/tls/api.key:ro
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - import ssl, urllib.request; urllib.request.urlopen('https://127.0.0.1:8000/healthz', timeout=3, context=ssl.create_default_context(cafile='/etc/clearmon/tls/ca.pem'))
