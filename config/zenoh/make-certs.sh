#!/usr/bin/env bash
# Make a private CA, a router certificate for 127.0.0.1/localhost and one client
# certificate per role (CN = operator, viewer, plant, runtime) for the TLS configs.
# Usage: config/zenoh/make-certs.sh [OUT_DIR]   (default: config/zenoh/certs)
set -euo pipefail
out="${1:-$(dirname "$0")/certs}"
days="${VIRGORT_CERT_DAYS:-365}"
mkdir -p "$out"
cd "$out"
umask 077
# The CA: signs every certificate below; clients and the router trust only it.
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
  -keyout ca.key -out ca.pem -days "$days" -subj "/CN=virgort-ca" 2>/dev/null
sign() {  # sign NAME CN EXT
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -keyout "$1.key" -out "$1.csr" -subj "/CN=$2" 2>/dev/null
  printf '%s\n' "$3" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial \
    -out "$1.pem" -days "$days" -extfile "$1.ext" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}
sign router router "subjectAltName=IP:127.0.0.1,DNS:localhost
extendedKeyUsage=serverAuth,clientAuth"
for role in operator viewer plant runtime; do
  sign "$role" "$role" "subjectAltName=DNS:$role
extendedKeyUsage=clientAuth"
done
rm -f ca.srl
echo "certificates written to $out"
