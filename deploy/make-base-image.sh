#!/usr/bin/env bash
# Makes the base images deploy/Dockerfile starts from, debian:12 and
# debian:12-slim, out of Debian packages alone (debootstrap + docker import),
# for machines that reach a Debian mirror but no image registry. A no-op
# for each tag that already exists. Needs root, docker and debootstrap.
#   deploy/make-base-image.sh [MIRROR]   (default: the mirror apt uses here)
set -euo pipefail

have() { docker image inspect "$1" > /dev/null 2>&1; }
if have debian:12 && have debian:12-slim; then
  echo "make-base-image: debian:12 and debian:12-slim exist"
  exit 0
fi

mirror="${1:-}"
if [ -z "$mirror" ]; then
  # The first Debian archive apt is configured with (deb822 or one-line).
  # (grep says 2 for a file that is not there; what it found still counts.)
  mirror=$({ grep -hsE '^(URIs:|deb )' /etc/apt/sources.list.d/*.sources /etc/apt/sources.list.d/*.list \
      /etc/apt/sources.list || true; } | grep -v security | head -1 |
      sed -E 's/^URIs:[[:space:]]*//; s/^deb (\[[^]]*\] )?//; s/[[:space:]].*//')
fi
[ -n "$mirror" ] || { echo "make-base-image: no Debian mirror given or configured" >&2; exit 1; }
command -v debootstrap > /dev/null || { echo "make-base-image: debootstrap is not installed" >&2; exit 1; }

dir="$(mktemp -d /var/tmp/treeray-base.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
echo "make-base-image: debootstrap bookworm from $mirror"
debootstrap --variant=minbase bookworm "$dir" "$mirror" > "$dir.log" 2>&1 || {
  tail -20 "$dir.log" >&2
  rm -f "$dir.log"
  exit 1
}
rm -f "$dir.log"
# What the official slim images trim: package caches and lists, and the
# documentation, manuals and translations (licences kept), now and in
# every package installed later.
rm -rf "$dir"/var/cache/apt/archives/*.deb "$dir"/var/lib/apt/lists/*
cat > "$dir/etc/dpkg/dpkg.cfg.d/slim" <<'CFG'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/locale/*
CFG
find "$dir/usr/share/doc" -mindepth 1 ! -name copyright ! -type d -delete 2> /dev/null || true
rm -rf "$dir"/usr/share/man/* "$dir"/usr/share/groff/* "$dir"/usr/share/info/* "$dir"/usr/share/lintian/* \
    "$dir"/usr/share/locale/*
tar -C "$dir" -c . | docker import - debian:12 > /dev/null
docker tag debian:12 debian:12-slim
echo "make-base-image: made debian:12 and debian:12-slim ($(docker image inspect -f '{{.Size}}' debian:12) bytes)"
