#!/usr/bin/env bash
# Makes the cell's certificate authority and one certificate per service (or host) for zenoh's mutual TLS.
# The certificate's common name is the service name: the router's access control (deploy/zenoh/router.json5)
# grants publication rights by it. Private keys stay on the machine that runs the service; never commit them.
#
#   deploy/certs.sh [NAME ...]          # default: the router, every service, and `operator` (CLI tools)
#   CERTS_DIR=DIR ROUTER_SANS="DNS:cellpc.example.org,IP:10.0.0.2" deploy/certs.sh
#
# Writes DIR/ca.crt, DIR/ca.key (keep offline at a real site), and DIR/NAME/{ca.crt,service.crt,service.key}.
# The router's certificate is also a TLS server certificate for DNS:router, DNS:localhost, IP:127.0.0.1 and any
# ROUTER_SANS (the names the workstation connects to). Existing files are kept (remove DIR to start over).
# Lifetimes: the CA CA_DAYS (3650, ten years), each service CERT_DAYS (397: yearly rotation with a month's margin,
# the longest the CA/Browser Forum allows a TLS server certificate), never beyond the CA's own expiry. The zenoh
# configurations set close_link_on_expiration, so a link ends when its certificate expires.
set -euo pipefail
dir="${CERTS_DIR:-$(cd "$(dirname "$0")" && pwd)/certs}"
days="${CERT_DAYS:-397}"
ca_days="${CA_DAYS:-3650}"
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(router sim sensing ergonomics intent planner driver recorder dashboard operator)
mkdir -p "$dir"
umask 077

if [ ! -f "$dir/ca.crt" ]; then
    openssl req -x509 -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -sha256 -days "$ca_days" \
        -subj "/O=comanip/CN=comanip cell CA" -keyout "$dir/ca.key" -out "$dir/ca.crt" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
    echo "certs: made the CA $dir/ca.crt" >&2
fi

for name in "${names[@]}"; do
    case "$name" in *[!a-z0-9_-]*|"") echo "certs: bad name '$name' (a-z, 0-9, _ and - only)" >&2; exit 2 ;; esac
    out="$dir/$name"
    [ -f "$out/service.crt" ] && continue
    # A certificate that would outlive its CA is cut to the CA's expiry (its chain ends there anyway).
    left=$(( ($(date -d "$(openssl x509 -enddate -noout -in "$dir/ca.crt" | cut -d= -f2)" +%s) - $(date +%s)) / 86400 ))
    [ "$left" -ge 1 ] || { echo "certs: the CA $dir/ca.crt has expired or expires today; make a new one" >&2; exit 1; }
    cert_days=$(( days < left ? days : left ))
    mkdir -p "$out"
    sans="DNS:$name"
    # The router is also the TLS server every client verifies: it needs the names clients connect to.
    [ "$name" = router ] && sans="DNS:router,DNS:localhost,IP:127.0.0.1${ROUTER_SANS:+,$ROUTER_SANS}"
    ext="$(mktemp)"
    printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' \
        "$sans" >"$ext"
    openssl req -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -sha256 \
        -subj "/O=comanip/CN=$name" -keyout "$out/service.key" -out "$out/service.csr" 2>/dev/null
    openssl x509 -req -in "$out/service.csr" -CA "$dir/ca.crt" -CAkey "$dir/ca.key" -CAcreateserial \
        -days "$cert_days" -sha256 -extfile "$ext" -out "$out/service.crt" 2>/dev/null
    rm -f "$out/service.csr" "$ext"
    cp "$dir/ca.crt" "$out/ca.crt"
    # Containers run as root but a workstation user may not: readable by the owner only, as ssh keys are.
    chmod 600 "$out/service.key"
    chmod 644 "$out/service.crt" "$out/ca.crt"
    chmod 755 "$out"
    echo "certs: $name (CN=$name, $sans, $cert_days days)" >&2
done
