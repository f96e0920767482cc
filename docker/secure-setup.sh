#!/bin/sh
# Credentials and Zenoh configs of the secured plant (docker/compose.secure.yaml):
#
#   docker/secure-setup.sh                     # once; again to rotate (see docs/deploy.md)
#   docker compose -f docker/compose.yaml -f docker/compose.secure.yaml up --build -d
#
# Writes into docker/secrets/ (git- and docker-ignored; CLEARMON_SECRETS overrides):
#   tls/            the plant CA and, per identity, its key, certificate and password
#   <name>.json5    the Zenoh config of each service, paths as mounted in its container
#   tls/router.users  the router's user/password dictionary
# Needs `clearmon` on PATH (pip install -e . or the Makefile's .venv/bin).
set -eu
cd "$(dirname "$0")"
OUT="${CLEARMON_SECRETS:-secrets}"
TLS="$OUT/tls"
ROUTER=tls/router:7447

# The router is reached as "router" on the compose network; the API's HTTPS on 127.0.0.1.
clearmon deploy certs --out "$TLS" --names router --hosts router,localhost,127.0.0.1
clearmon deploy certs --out "$TLS" \
  --names simulator-gearbox,simulator-spur,monitor-gearbox,monitor-spur,api

clearmon deploy config --role router --name router --certs "$TLS" --certs-as /etc/zenoh/tls \
  --listen tls/0.0.0.0:7447 --users plant-identities.toml --out "$OUT/router.json5"
for spec in simulator-gearbox:sensor:huddersfield-2stage simulator-spur:sensor:paper-spur \
            monitor-gearbox:monitor:huddersfield-2stage monitor-spur:monitor:paper-spur; do
  name=${spec%%:*}; rest=${spec#*:}; role=${rest%%:*}; machine=${rest#*:}
  clearmon deploy config --role "$role" --name "$name" --machine "$machine" --certs "$TLS" \
    --certs-as /etc/clearmon/tls --connect "$ROUTER" --out "$OUT/$name.json5"
done
clearmon deploy config --role api --name api --certs "$TLS" --certs-as /etc/clearmon/tls \
  --connect "$ROUTER" --out "$OUT/api.json5"

# The clearmon containers run as uid 10001: their key and config (mode 0600) must be theirs.
if [ "$(id -u)" = 0 ]; then
  for name in simulator-gearbox simulator-spur monitor-gearbox monitor-spur api; do
    chown 10001:10001 "$TLS/$name.key" "$OUT/$name.json5"
  done
else
  echo "not root: chown 10001:10001 the clearmon keys and configs in $OUT before 'up'" >&2
fi
