#!/usr/bin/env bash
# Installs rlgd as a systemd service, idempotently; --uninstall removes it.
#
#   deploy/install.sh                 # build (if needed) and install to /usr/local, /etc
#   deploy/install.sh --dry-run       # say what it would do
#   deploy/install.sh --uninstall     # remove it (a locally changed config is kept)
#   deploy/install.sh --uninstall --purge   # also /etc/rlgd and the accounts
#
# What it installs (deploy/README.md explains each):
#   PREFIX/bin/rlgd (and rlgmon if built)
#   PREFIX/share/doc/rlgd/    README.md, ARCHITECTURE.md, docs/ and the READMEs they link to
#   /etc/rlgd/rlgd.toml       config/default.toml with [log] level = "info" (never overwritten once changed)
#   /etc/rlgd/rlgd.env        RLGD_CAN=can0 (never overwritten once changed)
#   /etc/rlgd/iceoryx2.toml   iceoryx2 root path /run/rlgd/iceoryx2/, prefix rlgd_
#   /etc/systemd/system/rlgd.service, rlgd-sim.service
#   /usr/lib/sysusers.d/rlgd.conf, /usr/lib/tmpfiles.d/rlgd.conf
#   /etc/sudoers.d/rlgd       when sudo is installed
#   the user rlgd (group rlgd) and the group rlgd-sub; /run/rlgd
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
destdir=""
prefix=/usr/local
bin=""
users=1
uninstall=0
purge=0
dry=0

usage() {
    sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'
    cat <<EOF
Options:
  --prefix DIR    binaries and docs under DIR (default /usr/local)
  --destdir DIR   install into a staging root DIR (packaging, tests); implies no
                  account changes, no systemctl
  --bin FILE      install this rlgd binary instead of building target/release/rlgd
  --no-users      do not create (or, with --purge, delete) the accounts
  --uninstall     remove what this script installs
  --purge         with --uninstall: also /etc/rlgd (changed or not) and the accounts
  --dry-run       print the actions, change nothing
EOF
}

while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) prefix=${2:?--prefix needs a directory}; shift 2 ;;
        --destdir) destdir=${2:?--destdir needs a directory}; shift 2 ;;
        --bin) bin=${2:?--bin needs a file}; shift 2 ;;
        --no-users) users=0; shift ;;
        --uninstall) uninstall=1; shift ;;
        --purge) purge=1; shift ;;
        --dry-run) dry=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "install.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
[ -n "$destdir" ] && users=0

say() { echo "install.sh: $*"; }
# runs a command, or prints it with --dry-run
act() {
    if [ "$dry" = 1 ]; then echo "would: $*"; else "$@"; fi
}

# put_file SRC DST MODE [config]: installs SRC as DST unless identical; a
# config file that exists and differs is kept (locally changed)
put_file() {
    local src=$1 dst=$destdir$2 mode=$3 kind=${4:-}
    if [ -e "$dst" ] && cmp -s "$src" "$dst"; then
        say "unchanged $2"
    elif [ -e "$dst" ] && [ "$kind" = config ]; then
        say "kept $2 (changed locally; the shipped version differs, see deploy/README.md)"
    else
        act install -D -m "$mode" "$src" "$dst"
        say "installed $2"
    fi
}

# rm_file DST [config SRC]: removes DST; a config only if unchanged (or --purge)
rm_file() {
    local dst=$destdir$1 kind=${2:-} src=${3:-}
    [ -e "$dst" ] || return 0
    if [ "$kind" = config ] && [ "$purge" = 0 ] && ! cmp -s "$src" "$dst"; then
        say "kept $1 (changed locally; --purge removes it)"
        return 0
    fi
    act rm -f "$dst"
    say "removed $1"
}

systemd_running() { [ -z "$destdir" ] && [ -d /run/systemd/system ]; }

# the documentation, as paths in the repository: installed in the same layout
# under PREFIX/share/doc/rlgd, so that the links between the files resolve
doc=$prefix/share/doc/rlgd
doc_files=(README.md ARCHITECTURE.md deploy/README.md config/README.md benches/README.md
    fuzz/README.md clients/python/README.md)
for f in "$repo"/docs/*.md "$repo"/docs/report/*.png; do
    [ -e "$f" ] && doc_files+=("${f#"$repo"/}")
done
# its folders, deepest first, then PREFIX/share/doc/rlgd itself (removed when empty)
doc_dirs=(docs/report docs deploy config benches fuzz clients/python clients)

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# the files as installed (paths adjusted to --prefix)
{
    cat "$repo/config/default.toml"
    printf '\n[log]\n# journald under systemd; RUST_LOG (in /etc/rlgd/rlgd.env) overrides it\nlevel = "info"\n'
} >"$work/rlgd.toml"
for u in rlgd.service rlgd-sim.service; do
    sed -e "s#/usr/local/bin/#$prefix/bin/#g" -e "s#/usr/local/share/#$prefix/share/#g" \
        "$here/systemd/$u" >"$work/$u"
done
sed "s#/usr/local/bin/#$prefix/bin/#g" "$here/etc/sudoers" >"$work/sudoers"

units=(rlgd.service rlgd-sim.service)

if [ "$uninstall" = 1 ]; then
    if systemd_running; then
        for u in "${units[@]}"; do act systemctl disable --now "$u" 2>/dev/null || true; done
    fi
    for u in "${units[@]}"; do rm_file "/etc/systemd/system/$u"; done
    rm_file "$prefix/bin/rlgd"
    rm_file "$prefix/bin/rlgmon"
    for f in "${doc_files[@]}"; do rm_file "$doc/$f"; done
    for d in "${doc_dirs[@]/#/$doc/}" "$doc"; do
        [ -d "$destdir$d" ] && act rmdir "$destdir$d" 2>/dev/null || true
    done
    rm_file /usr/lib/sysusers.d/rlgd.conf
    rm_file /usr/lib/tmpfiles.d/rlgd.conf
    rm_file /etc/sudoers.d/rlgd
    rm_file /etc/rlgd/iceoryx2.toml config "$here/etc/iceoryx2.toml"
    rm_file /etc/rlgd/rlgd.env config "$here/etc/rlgd.env"
    rm_file /etc/rlgd/rlgd.toml config "$work/rlgd.toml"
    if [ -d "$destdir/etc/rlgd" ]; then
        if [ "$purge" = 1 ]; then
            act rm -rf "$destdir/etc/rlgd"
            say "removed /etc/rlgd"
        else
            act rmdir "$destdir/etc/rlgd" 2>/dev/null && say "removed /etc/rlgd" || true
        fi
    fi
    if [ -z "$destdir" ] && [ -d /run/rlgd ]; then
        act rm -rf /run/rlgd
        say "removed /run/rlgd"
    fi
    # iceoryx2's segments of rlgd (prefix rlgd_ in /etc/rlgd/iceoryx2.toml);
    # its node counter outlives every process
    if [ -z "$destdir" ] && [ "$purge" = 1 ] && compgen -G "/dev/shm/rlgd_*" >/dev/null; then
        act rm -f /dev/shm/rlgd_*
        say "removed /dev/shm/rlgd_*"
    fi
    if [ "$purge" = 1 ] && [ "$users" = 1 ]; then
        if getent passwd rlgd >/dev/null; then act userdel rlgd; say "removed user rlgd"; fi
        if getent group rlgd >/dev/null; then act groupdel rlgd; say "removed group rlgd"; fi
        if getent group rlgd-sub >/dev/null; then act groupdel rlgd-sub; say "removed group rlgd-sub"; fi
    fi
    systemd_running && act systemctl daemon-reload
    say "uninstalled"
    exit 0
fi

# the binary: given, or the release build (built if missing)
if [ -z "$bin" ]; then
    bin=${CARGO_TARGET_DIR:-$repo/target}/release/rlgd
    if [ ! -x "$bin" ]; then
        say "building $bin (cargo build --release)"
        act cargo build --release --manifest-path "$repo/Cargo.toml"
    fi
fi
if [ "$dry" = 0 ] && [ ! -x "$bin" ]; then
    echo "install.sh: no rlgd binary at $bin (give --bin FILE)" >&2
    exit 1
fi

# accounts: the service account (daemon and subscribers) and the group of
# people who may run subscriber tools as it
if [ "$users" = 1 ]; then
    if getent passwd rlgd >/dev/null; then
        say "unchanged user rlgd"
    else
        act useradd --system --user-group --no-create-home --home-dir /nonexistent \
            --shell /usr/sbin/nologin --comment "rlgd dither-stripping daemon" rlgd
        say "created user rlgd (group rlgd)"
    fi
    if getent group rlgd-sub >/dev/null; then
        say "unchanged group rlgd-sub"
    else
        act groupadd --system rlgd-sub
        say "created group rlgd-sub"
    fi
fi

put_file "$bin" "$prefix/bin/rlgd" 0755
rlgmon=$(dirname "$bin")/rlgmon
[ -x "$rlgmon" ] && put_file "$rlgmon" "$prefix/bin/rlgmon" 0755
for f in "${doc_files[@]}"; do put_file "$repo/$f" "$doc/$f" 0644; done
put_file "$work/rlgd.toml" /etc/rlgd/rlgd.toml 0644 config
put_file "$here/etc/rlgd.env" /etc/rlgd/rlgd.env 0644 config
put_file "$here/etc/iceoryx2.toml" /etc/rlgd/iceoryx2.toml 0644 config
for u in "${units[@]}"; do put_file "$work/$u" "/etc/systemd/system/$u" 0644; done
put_file "$here/etc/sysusers.conf" /usr/lib/sysusers.d/rlgd.conf 0644
put_file "$here/etc/tmpfiles.conf" /usr/lib/tmpfiles.d/rlgd.conf 0644
if command -v sudo >/dev/null 2>&1 || [ -d "$destdir/etc/sudoers.d" ]; then
    put_file "$work/sudoers" /etc/sudoers.d/rlgd 0440
else
    say "no sudo: /etc/sudoers.d/rlgd not installed (members of rlgd-sub need another way to run as rlgd)"
fi

# the config must be valid for the binary just installed
if [ "$dry" = 0 ]; then
    if ! out=$("$destdir$prefix/bin/rlgd" check-config "$destdir/etc/rlgd/rlgd.toml" 2>&1 >/dev/null); then
        echo "install.sh: /etc/rlgd/rlgd.toml is not valid: $out" >&2
        exit 1
    fi
fi

# /run/rlgd: systemd creates it (RuntimeDirectory=, tmpfiles.d at boot); without systemd here
if [ -z "$destdir" ]; then
    if [ -d /run/rlgd ]; then
        say "unchanged /run/rlgd"
    elif [ "$users" = 1 ] || getent passwd rlgd >/dev/null; then
        act install -d -o rlgd -g rlgd -m 0750 /run/rlgd
        say "created /run/rlgd"
    fi
fi

if systemd_running; then
    act systemctl daemon-reload
    say "next: systemctl enable --now rlgd.service   (or rlgd-sim.service for the simulated gyro)"
else
    say "systemd is not running here: units installed, not started (deploy/README.md, Operating)"
fi
say "done"
