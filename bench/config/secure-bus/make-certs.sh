#!/usr/bin/env bash
# Makes the certificates of the secure-bus example into ./certs (OpenSSL): a certificate
# authority, the hub's certificate (the bench machine that listens; names: HUB_NAMES, default
# localhost and 127.0.0.1) and one client certificate per peer, its common name the peer's name
# (the access-control file matches on it). Keys are P-256; certificates last DAYS (default 365).
#
#   bash make-certs.sh                                   # loopback, as the tests use it
#   HUB_NAMES="DNS:bench.lab,IP:192.168.1.20" bash make-certs.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
days=${DAYS:-365}
names=${HUB_NAMES:-DNS:localhost,IP:127.0.0.1}
mkdir -p certs
cd certs
key() { openssl ecparam -name prime256v1 -genkey -noout -out "$1" 2>/dev/null; }
key ca-key.pem
openssl req -x509 -new -key ca-key.pem -sha256 -days "$days" -subj "/CN=bumpstop bench CA" \
    -addext "basicConstraints=critical,CA:true" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out ca.pem 2>/dev/null
# sign NAME USAGE SUBJECT-ALT-NAMES
sign() {
    key "$1-key.pem"
    openssl req -new -key "$1-key.pem" -subj "/CN=$1" -out "$1.csr" 2>/dev/null
    printf 'basicConstraints=CA:false\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=%s\nsubjectAltName=%s\n' \
        "$2" "$3" > "$1.ext"
    openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -sha256 \
        -days "$days" -extfile "$1.ext" -out "$1.pem" 2>/dev/null
    rm -f "$1.csr" "$1.ext"
}
sign hub serverAuth "$names"
sign imu-device clientAuth DNS:imu-device
sign bench clientAuth DNS:bench
chmod 600 ./*-key.pem
echo "make-certs: CA, hub ($names), imu-device and bench in $(pwd)"
