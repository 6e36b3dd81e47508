#!/usr/bin/env bash
# A PostgreSQL server for tests/test_postgres.py: Debian's `postgresql` package, installed when missing.
# Quick (one glob) when a server is there already. Outside CI a failed install is a warning, not an
# error: `make test` goes on and that test skips, printing why. In CI (CI=true) it is an error.
set -uo pipefail

have_server() {
    compgen -G "/usr/lib/postgresql/*/bin/initdb" >/dev/null || command -v initdb >/dev/null
}

give_up() {
    if [ "${CI:-}" = "true" ]; then
        echo "ensure_postgres: error: $* (CI needs the PostgreSQL server for tests/test_postgres.py)" >&2
        exit 1
    fi
    echo "ensure_postgres: warning: $*; tests/test_postgres.py will skip" >&2
    exit 0
}

have_server && exit 0
command -v apt-get >/dev/null || give_up "no PostgreSQL server and no apt-get to install one"
SUDO=()
if [ "$(id -u)" -ne 0 ]; then
    sudo -n true 2>/dev/null || give_up "no PostgreSQL server, and installing one needs root (sudo apt-get install postgresql)"
    SUDO=(sudo -n)
fi
echo "ensure_postgres: installing Debian's postgresql package (once)"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq || give_up "apt-get update failed"
"${SUDO[@]}" apt-get install -y -qq --no-install-recommends postgresql >/dev/null || give_up "apt-get install postgresql failed"
have_server || give_up "postgresql is installed but no initdb was found under /usr/lib/postgresql/*/bin"
