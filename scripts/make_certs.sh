#!/usr/bin/env bash
# Makes what an authenticated, encrypted cotrain run needs (docs/service.md, "Security"):
#   OUT_DIR/ca.pem, ca.key          a local certificate authority (actors: --tls-ca OUT_DIR/ca.pem)
#   OUT_DIR/server.pem, server.key  the learner's certificate, signed by that CA, with SANs for
#                                   localhost, 127.0.0.1, ::1 and the given names and IPs
#                                   (learner: --tls-cert OUT_DIR/server.pem --tls-key OUT_DIR/server.key)
#   OUT_DIR/token                   a random shared token, mode 0600 (both: --token-file OUT_DIR/token)
# Usage: scripts/make_certs.sh OUT_DIR [--hosts h1,h2,...] [--ips ip1,ip2,...] [--days N]
# Idempotent: existing files are kept; the server certificate is made again only when it is
# missing, does not match the CA, or lacks one of the requested names. Private keys and the token
# are written with mode 0600. Needs openssl.
set -euo pipefail

usage() { sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; }
# Bad input (and a failed openssl step): one line on stderr, exit 2.
die() { echo "make_certs.sh: error: $*" >&2; exit 2; }

OUT=""
HOSTS=""
IPS=""
DAYS=825
while [ $# -gt 0 ]; do
  case "$1" in
    --hosts) [ $# -ge 2 ] || die "--hosts needs a value"; HOSTS=$2; shift 2 ;;
    --ips) [ $# -ge 2 ] || die "--ips needs a value"; IPS=$2; shift 2 ;;
    --days) [ $# -ge 2 ] || die "--days needs a value"; DAYS=$2; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) die "unknown option '$1' (see make_certs.sh --help)" ;;
    *) [ -z "$OUT" ] || die "more than one OUT_DIR ('$OUT' and '$1')"; OUT=$1; shift ;;
  esac
done
[ -n "$OUT" ] || die "OUT_DIR is required (see make_certs.sh --help)"
[ ! -e "$OUT" ] || [ -d "$OUT" ] || die "OUT_DIR '$OUT' exists and is not a directory"
case "$DAYS" in ''|*[!0-9]*|0|00*) die "--days must be a positive integer, got '$DAYS'" ;; esac
[ "${#DAYS}" -le 6 ] || die "--days must be at most 999999, got '$DAYS'"
command -v openssl >/dev/null || die "openssl not found (apt-get install openssl)"

# Subject alternative names: always localhost and the loopback addresses.
SAN="DNS:localhost,IP:127.0.0.1,IP:0:0:0:0:0:0:0:1"
IFS=',' read -r -a host_list <<<"$HOSTS"
for h in "${host_list[@]}"; do
  [ -n "$h" ] || continue
  [[ "$h" =~ ^(\*\.)?[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?)*$ ]] ||
    die "--hosts: '$h' is not a DNS name"
  SAN="$SAN,DNS:$h"
done
IFS=',' read -r -a ip_list <<<"$IPS"
for ip in "${ip_list[@]}"; do
  [ -n "$ip" ] || continue
  if [[ "$ip" =~ ^([0-9]{1,3})\.([0-9]{1,3})\.([0-9]{1,3})\.([0-9]{1,3})$ ]]; then
    for o in "${BASH_REMATCH[@]:1}"; do [ "$o" -le 255 ] || die "--ips: '$ip' is not an IPv4 address"; done
  elif [[ "$ip" == *:* ]]; then
    # IPv6: written the way openssl prints it (8 groups, no leading zeros) so that the check below
    # finds it in an existing certificate.
    v6=$(/usr/bin/python3 -c 'import ipaddress, sys
a = ipaddress.IPv6Address(sys.argv[1])
print(":".join("%X" % int(g, 16) for g in a.exploded.split(":")))' "$ip" 2>/dev/null) ||
      die "--ips: '$ip' is not an IP address"
    ip=$v6
  else
    die "--ips: '$ip' is not an IP address"
  fi
  SAN="$SAN,IP:$ip"
done

umask 077
mkdir -p "$OUT"
cd "$OUT"
wrote=()
kept=()

# The CA.
if [ -s ca.pem ] && [ -s ca.key ]; then
  kept+=("ca.pem" "ca.key")
else
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -keyout ca.key.tmp -out ca.pem.tmp -days 3650 -subj "/CN=cotrain local CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    2>/dev/null || die "openssl could not make the CA"
  mv ca.key.tmp ca.key
  mv ca.pem.tmp ca.pem
  chmod 0644 ca.pem
  rm -f server.pem  # signed by a CA that is gone
  wrote+=("ca.pem" "ca.key")
fi

# Does server.pem exist, verify against ca.pem and carry every requested name?
server_ok() {
  [ -s server.pem ] && [ -s server.key ] || return 1
  openssl verify -CAfile ca.pem server.pem >/dev/null 2>&1 || return 1
  local have want
  have=$(openssl x509 -in server.pem -noout -ext subjectAltName 2>/dev/null | tail -n +2 |
         tr -d ' ' | tr ',' '\n' | sed 's/^IPAddress:/IP:/' | sort -u)
  want=$(echo "$SAN" | tr ',' '\n' | sort -u)
  local w
  while read -r w; do
    [ -n "$w" ] || continue
    grep -qxiF "$w" <<<"$have" || return 1
  done <<<"$want"
  # The key must belong to the certificate.
  [ "$(openssl x509 -in server.pem -noout -pubkey 2>/dev/null)" = \
    "$(openssl pkey -in server.key -pubout 2>/dev/null)" ] || return 1
}

if server_ok; then
  kept+=("server.pem" "server.key")
else
  [ -s server.key ] || {
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out server.key.tmp \
      2>/dev/null || die "openssl could not make the server key"
    mv server.key.tmp server.key
    wrote+=("server.key")
  }
  cat >server.ext.tmp <<EOF
basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth
subjectAltName=$SAN
EOF
  openssl req -new -key server.key -subj "/CN=cotrain-learner" -out server.csr.tmp 2>/dev/null ||
    die "openssl could not make the certificate request (is server.key a valid key?)"
  openssl x509 -req -in server.csr.tmp -CA ca.pem -CAkey ca.key -CAcreateserial -days "$DAYS" \
    -extfile server.ext.tmp -out server.pem.tmp 2>/dev/null || die "openssl could not sign server.pem"
  rm -f server.csr.tmp server.ext.tmp ca.srl
  mv server.pem.tmp server.pem
  chmod 0644 server.pem
  wrote+=("server.pem")
fi

# The shared token: 32 random bytes as 64 hex characters.
if [ -s token ]; then
  kept+=("token")
else
  openssl rand -hex 32 >token.tmp || die "openssl could not make the token"
  mv token.tmp token
  wrote+=("token")
fi
chmod 0600 ca.key server.key token

dir=$(pwd)
for f in "${wrote[@]}"; do echo "make_certs.sh: wrote $dir/$f"; done
for f in "${kept[@]}"; do echo "make_certs.sh: kept  $dir/$f (already there)"; done
echo "make_certs.sh: server certificate names: $SAN"
echo "  learner: cotrain-learner --tls-cert $dir/server.pem --tls-key $dir/server.key --token-file $dir/token ..."
echo "  actor:   cotrain-actor --tls-ca $dir/ca.pem --token-file $dir/token ..."
