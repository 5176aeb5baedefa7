#!/usr/bin/env bash
# Checks the runtime stage of deploy/container/Containerfile without a container engine: a Debian 12
# minbase tree (debootstrap) stands for debian:12-slim, the stage's ARGs and RUN instructions run in it
# (chroot), its COPY --from=build takes the binaries of a host build (Debian 12 too: the same ABI), and
# then, as the image's user, the binaries link, serve, answer the healthcheck and render.
# Usage (as root): deploy/container/check_debootstrap.sh [BIN_DIR]     (default build/bin)
# Exits 0 when every step passes, 1 when one fails, 77 (skipped) when not root or the mirror is unreachable.
# Cache: build/container-rootfs/base (the debootstrap tree, made once) and .../archives (the .debs);
# every run starts from a fresh copy of the base in .../rootfs.
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
containerfile="$repo/deploy/container/Containerfile"
bin_dir=$(realpath -m "${1:-$repo/build/bin}")
mirror=${MIRROR:-http://deb.debian.org/debian}
cache="$repo/build/container-rootfs"
base="$cache/base" root="$cache/rootfs"
t_start=$SECONDS

[ "$(id -u)" -eq 0 ] || { echo "SKIP: needs root (debootstrap, chroot, mounts)"; exit 77; }
# Root in a container may still be refused mounts (no CAP_SYS_ADMIN): that is the machine, not the image.
probe=$(mktemp -d)
if mount -t tmpfs -o size=1m envgrid-probe "$probe" 2>/dev/null; then
  umount "$probe"
  rmdir "$probe"
else
  rmdir "$probe"
  echo "SKIP: this machine does not allow mounts (chroot needs /proc and /dev)"
  exit 77
fi
command -v curl >/dev/null || { echo "FAIL: needs curl (deploy/setup.sh installs it)"; exit 1; }
curl -fsS --max-time 20 -o /dev/null "$mirror/dists/bookworm/Release" 2>/dev/null ||
  { echo "SKIP: cannot reach the mirror $mirror"; exit 77; }

failed=0
pass() { echo "PASS: $*"; }
fail() { echo "FAIL: $*"; failed=1; }
# A failure after which the later steps mean nothing.
fatal() {
  echo "FAIL: $*"
  echo "FAIL: container check stopped after a failed step ($((SECONDS - t_start)) s)"
  exit 1
}

for b in envgrid-server envgrid-worker; do
  [ -x "$bin_dir/$b" ] || fatal "no $bin_dir/$b: build it first (deploy/build.sh) or give the folder"
done

# --- The runtime stage, as instructions with their continuation lines joined.
stage=()
cur=""
while IFS= read -r line || [ -n "$line" ]; do
  if [ -z "$cur" ] && [[ "$line" =~ ^[[:space:]]*(#|$) ]]; then continue; fi
  if [[ "$line" == *\\ ]]; then
    cur+="${line%\\} "
    continue
  fi
  cur+="$line"
  [[ "$cur" =~ ^FROM[[:space:]] ]] && stage=()  # only the last stage ships
  stage+=("$cur")
  cur=""
done <"$containerfile"
[[ "${stage[0]:-}" =~ ^FROM[[:space:]]+debian:12-slim ]] ||
  fatal "the last stage of $containerfile is '${stage[0]:-}', expected FROM debian:12-slim (what this check stands for)"

# --- The base tree (cached), then a fresh copy of it.
mounts=()
server_pid=""
cleanup() {
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  local i
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do umount "${mounts[i]}" 2>/dev/null || umount -l "${mounts[i]}" || true; done
  mounts=()
}
trap cleanup EXIT
mounted_below() { awk -v r="$1/" 'index($2 "/", r) == 1 {print $2}' /proc/self/mounts; }

mkdir -p "$cache/archives"
command -v debootstrap >/dev/null || {
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap
} >"$cache/apt-get.log" 2>&1 || fatal "cannot install debootstrap with apt-get (log: $cache/apt-get.log)"
if [ -f "$base/.envgrid-complete" ]; then
  pass "debootstrap: cached minbase tree $base reused"
else
  [ -z "$(mounted_below "$base")" ] || fatal "something is still mounted below $base: $(mounted_below "$base")"
  rm -rf --one-file-system "$base"
  t=$SECONDS
  debootstrap --variant=minbase --cache-dir="$cache/archives" bookworm "$base" "$mirror" >"$cache/debootstrap.log" 2>&1 ||
    fatal "debootstrap --variant=minbase bookworm $base $mirror (log: $cache/debootstrap.log)"
  touch "$base/.envgrid-complete"
  pass "debootstrap --variant=minbase bookworm ($((SECONDS - t)) s)"
fi
# Never delete through a mount a crashed run left behind (a bound /dev would go with it).
[ -z "$(mounted_below "$root")" ] || fatal "something is still mounted below $root: $(mounted_below "$root")"
rm -rf --one-file-system "$root"
t=$SECONDS
cp -a "$base" "$root"
rm "$root/.envgrid-complete"
pass "fresh copy of the base tree ($((SECONDS - t)) s, $(du -sh "$root" | cut -f1))"

# What debian:12-slim has and minbase lacks: the same apt sources (with updates and security), the
# slim image's dpkg exclusions (no docs, man pages, locales), a resolver configuration.
rm -f "$root/etc/apt/sources.list"
cat >"$root/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $mirror
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: ${mirror%/debian}/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
cat >"$root/etc/dpkg/dpkg.cfg.d/docker" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
EOF
cp -L /etc/resolv.conf "$root/etc/resolv.conf"
mount -t proc proc "$root/proc" && mounts+=("$root/proc") || fatal "mount proc on $root/proc"
mount --bind /dev "$root/dev" && mounts+=("$root/dev") || fatal "bind /dev on $root/dev"
mount --bind "$cache/archives" "$root/var/cache/apt/archives" && mounts+=("$root/var/cache/apt/archives") ||
  fatal "bind the .deb cache on $root/var/cache/apt/archives"

# --- The stage's instructions, in order.
args=()  # NAME=value, as RUN sees its ARGs
user="" workdir="/" entrypoint=() healthcheck=() volumes=()
# The words of an exec-form ["a", "b"] (no quotes or commas inside them: this file has none).
exec_form() { grep -o '"[^"]*"' <<<"$1" | tr -d '"'; }
for ins in "${stage[@]:1}"; do
  keyword=${ins%% *} rest=${ins#* }
  case "$keyword" in
    ARG)
      [[ "$rest" =~ ^([A-Za-z_][A-Za-z0-9_]*)=\"?([^\"]*)\"?$ ]] || fatal "ARG without a value: $ins"
      args+=("${BASH_REMATCH[1]}=${BASH_REMATCH[2]}")
      [ "${BASH_REMATCH[1]}" = RUNTIME_PACKAGES ] && echo "INFO: RUNTIME_PACKAGES: ${BASH_REMATCH[2]}"
      ;;
    RUN)
      t=$SECONDS
      if chroot "$root" /usr/bin/env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
        HOME=/root "${args[@]}" /bin/sh -c "cd '$workdir' && $rest" >"$cache/run.log" 2>&1; then
        pass "RUN ${rest:0:70}... ($((SECONDS - t)) s)"
      else
        tail -20 "$cache/run.log"
        fatal "RUN $rest"
      fi
      ;;
    COPY)
      read -ra words <<<"$rest"
      [ "${words[0]}" = "--from=build" ] || fatal "this check emulates only COPY --from=build, not: $ins"
      dest=${words[-1]}
      for src in "${words[@]:1:${#words[@]}-2}"; do install -m 0755 "$bin_dir/$(basename "$src")" "$root$dest"; done
      pass "COPY --from=build: $(basename -a "${words[@]:1:${#words[@]}-2}" | tr '\n' ' ')from $bin_dir to $dest"
      ;;
    USER) user=$rest ;;
    WORKDIR)
      workdir=$rest
      mkdir -p "$root$workdir"
      ;;
    VOLUME) volumes+=("$rest") ;;
    ENTRYPOINT) mapfile -t entrypoint < <(exec_form "$rest") ;;
    HEALTHCHECK) mapfile -t healthcheck < <(exec_form "${rest#*CMD}") ;;
    EXPOSE | CMD | LABEL) ;;
    *) fatal "this check does not emulate $keyword: $ins" ;;
  esac
done

# --- The image's user, its state folder, its commands.
uid=$(chroot "$root" id -u "$user" 2>/dev/null) gid=$(chroot "$root" id -g "$user" 2>/dev/null) ||
  fatal "USER '$user' does not exist in the image"
[ "$uid:$gid" = "10001:10001" ] && pass "USER $user is uid:gid $uid:$gid" ||
  fail "USER $user is uid:gid $uid:$gid, expected 10001:10001 (what deploy/kubernetes/envgrid.yaml runs as)"
home=$(chroot "$root" getent passwd "$user" | cut -d: -f6)
for v in "${volumes[@]}"; do
  owner=$(stat -c %u:%g "$root$v" 2>/dev/null || echo missing)
  [ "$owner" = "$uid:$gid" ] && pass "VOLUME $v is owned by $user" || fail "VOLUME $v is $owner, expected $uid:$gid"
done
for what in "ENTRYPOINT ${entrypoint[0]:-}" "HEALTHCHECK CMD ${healthcheck[0]:-}"; do
  cmd=${what##* }
  [ -n "$cmd" ] && [ -x "$root$cmd" ] && pass "$what is an executable of the image" ||
    fail "$what: not an executable of the image"
done
# A command line, not a function: started in the background it is the server's own pid (all exec).
as_user=(chroot --userspec="$uid:$gid" "$root" /usr/bin/env -i PATH=/usr/local/bin:/usr/bin:/bin HOME="$home"
  /bin/sh -c 'cd "$0" && exec "$@"' "$workdir")

for b in envgrid-server envgrid-worker; do
  if out=$("${as_user[@]}" ldd "/usr/local/bin/$b" 2>&1) && ! grep -q "not found" <<<"$out"; then
    pass "ldd /usr/local/bin/$b: all $(grep -c '=>' <<<"$out") libraries found"
  else
    fail "ldd /usr/local/bin/$b: not found: $(grep "not found" <<<"$out" | awk '{print $1}' | paste -sd' ')"
  fi
done

# --- Serve (port 0: the host's network is shared, so let the server pick a free port) and probe.
state=${volumes[0]:-/var/lib/envgrid}
"${as_user[@]}" /usr/local/bin/envgrid-server serve --listen 127.0.0.1:0 --state-dir "$state" >"$cache/server.log" 2>&1 &
server_pid=$!
url=""
for _ in $(seq 100); do
  url=$(grep -o 'listening on http://[0-9.]*:[0-9]*' "$cache/server.log" | head -1 | cut -d' ' -f3) || true
  [ -n "$url" ] || ! kill -0 "$server_pid" 2>/dev/null && break
  sleep 0.1
done
[ -n "$url" ] || { tail -5 "$cache/server.log"; fatal "envgrid-server serve did not start (log: $cache/server.log)"; }
t0=$(date +%s%N) ready=""
for _ in $(seq 60); do
  if "${as_user[@]}" "${healthcheck[@]}" --url "$url/readyz" >/dev/null 2>&1; then
    ready="$((($(date +%s%N) - t0) / 1000000)) ms"
    break
  fi
  sleep 0.5
done
[ -n "$ready" ] && pass "envgrid-server serve on $url: HEALTHCHECK CMD + --url $url/readyz exits 0 after $ready" ||
  fail "healthcheck --url $url/readyz did not exit 0 within 30 s"
# Nobody listens on port 1 (privileged, and tcpmux is not run anywhere).
for probe in "http://127.0.0.1:1/readyz" "$url/no-such-path"; do
  set +e
  msg=$("${as_user[@]}" "${healthcheck[@]}" --url "$probe" --timeout 5 2>&1)
  rc=$?
  set -e
  [ "$rc" -eq 1 ] && [ "$(wc -l <<<"$msg")" -eq 1 ] && pass "healthcheck --url $probe exits 1: $msg" ||
    fail "healthcheck --url $probe: exit $rc (expected 1 and one line): $msg"
done

# --- Render as the worker image would.
if "${as_user[@]}" /usr/local/bin/envgrid-worker make-demo /tmp/demo >"$cache/worker.log" 2>&1; then
  pass "envgrid-worker make-demo /tmp/demo: $(ls "$root/tmp/demo" | tr '\n' ' ')"
else
  fail "envgrid-worker make-demo /tmp/demo: $(tail -1 "$cache/worker.log")"
fi
t=$SECONDS
if "${as_user[@]}" /usr/local/bin/envgrid-worker render /tmp/demo/room.gltf --env /tmp/demo/sky.exr -o /tmp/demo/out.exr \
  --width 32 --height 24 --spp 2 >>"$cache/worker.log" 2>&1 &&
  [ "$(head -c 4 "$root/tmp/demo/out.exr" | od -An -tx1 | tr -d ' ')" = "762f3101" ]; then
  pass "envgrid-worker render 32x24, 2 spp: /tmp/demo/out.exr, $(stat -c %s "$root/tmp/demo/out.exr") bytes of OpenEXR ($((SECONDS - t)) s)"
else
  fail "envgrid-worker render 32x24, 2 spp: no OpenEXR written: $(tail -1 "$cache/worker.log")"
fi

kill "$server_pid"
set +e
wait "$server_pid"
rc=$?
set -e
server_pid=""
[ "$rc" -eq 0 ] && pass "envgrid-server stopped on SIGTERM (exit 0)" || fail "envgrid-server exited $rc on SIGTERM"

cleanup
echo "INFO: rootfs with the runtime packages: $(du -sh --one-file-system "$root" | cut -f1)" \
  "(minbase tree: $(du -sh --one-file-system "$base" | cut -f1))"
if [ "$failed" -eq 0 ]; then
  echo "PASS: container runtime stage checked ($((SECONDS - t_start)) s)"
else
  echo "FAIL: container runtime stage ($((SECONDS - t_start)) s)"
fi
exit "$failed"
